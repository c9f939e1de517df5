"""Trajectory and metrics fingerprints: prove a refactor left the planner's arithmetic unchanged.

Runs a fixed set of short scenario runs (every map, both tracking modes, both global
planners, comms failure, damping, the presets, the joint LM solver, the per-robot
runtime, the ORCA baseline) and hashes each run's recorded times, positions and
velocities bytes (and the GBP-vs-LM gaps where recorded). A few runs also go through
``run_scenario`` into a results folder, and their ``metrics.json`` is hashed without its
wall-clock and machine fields (``wall_time_s``, ``summary``, ``versions``): label
``<case>:metrics``. ``--write FILE`` stores the hashes; ``--check FILE`` reruns and
compares, listing every entry that is no longer byte-identical (exit code 1 if any).

    python benchmarks/fingerprint.py --write /tmp/fp_before.json
    # ... refactor ...
    python benchmarks/fingerprint.py --check /tmp/fp_before.json
    python benchmarks/fingerprint.py --check benchmarks/fingerprints.json   # CI (.ci/run)

The planner is chaotic at the rounding level (two orderings of one sum diverge within a few
hundred timesteps), so only byte equality is evidence of unchanged behaviour. So that the
committed baseline holds on any x86-64 machine with AVX2, the script pins numpy's SIMD
dispatch below AVX-512 and OpenBLAS's kernels to Haswell before numpy is imported.
"""

from __future__ import annotations

import os

# before numpy is imported: the same kernels on every x86-64 machine with AVX2
os.environ.setdefault("NPY_DISABLE_CPU_FEATURES", "X86_V4 AVX512_ICL AVX512_SPR")
os.environ.setdefault("OPENBLAS_CORETYPE", "Haswell")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from gbp_gtsam.scenarios.config.presets import apply_preset  # noqa: E402
from gbp_gtsam.scenarios.config.scenario import load_scenario  # noqa: E402
from gbp_gtsam.scenarios.runs import ScenarioRunner, run_scenario  # noqa: E402

#: (label, scenario, scenario overrides, steps, preset, runner options); runner option
#: ``runtime="per-robot"`` runs the robots on the in-memory per-robot runtime
CASES: list[tuple[str, str, dict, int, str | None, dict]] = [
    ("circle", "circle", {}, 120, None, {}),
    ("circle_obstacles", "circle_obstacles", {}, 120, None, {}),
    ("circle_gbpplanner", "circle", {}, 100, "gbpplanner", {}),
    ("circle_damped", "circle", {"planning__damping": 0.5}, 100, None, {}),
    (
        "junction_pt_comms",
        "junction",
        {"mode": "pt", "robots__count": 20, "planning__comms_failure": 0.3},
        150,
        None,
        {},
    ),
    ("junction_wt", "junction", {"mode": "wt", "robots__count": 20}, 150, None, {}),
    ("junction_magics", "junction", {"mode": "pt", "robots__count": 12}, 100, "magics", {}),
    (
        "complex_sp_pt",
        "complex",
        {"mode": "pt", "planner": "sp", "robots__count": 8},
        150,
        None,
        {},
    ),
    (
        "complex_rrt_wt",
        "complex",
        {"mode": "wt", "planner": "rrtstar", "robots__count": 6},
        100,
        None,
        {},
    ),
    ("complex_solo_pt", "complex_solo", {"mode": "pt"}, 150, None, {}),
    ("junction_solo_wt", "junction_solo", {"mode": "wt"}, 150, None, {}),
    ("junction_lm", "junction", {"mode": "pt", "robots__count": 4}, 30, None, {"solver": "lm"}),
    (
        "junction_gap",
        "junction",
        {"mode": "pt", "robots__count": 6},
        30,
        None,
        {"record_gap": True},
    ),
    (
        "junction_per_robot",
        "junction",
        {"mode": "pt", "robots__count": 8, "planning__comms_failure": 0.2},
        80,
        None,
        {"runtime": "per-robot"},
    ),
    ("circle_per_robot", "circle", {"robots__count": 8}, 60, None, {"runtime": "per-robot"}),
    ("junction_orca", "junction", {"mode": "orca", "robots__count": 20}, 150, None, {}),
]

#: cases whose metrics.json (through run_scenario) is fingerprinted too
METRICS_CASES = ("junction_pt_comms", "complex_sp_pt", "junction_gap", "junction_orca")
#: metrics.json fields that depend on the clock or the machine, left out of the hash
VOLATILE = ("wall_time_s", "summary", "versions")


def _scenario(name: str, overrides: dict, preset: str | None):
    sc = load_scenario(name).replace(**overrides)
    return sc if preset is None else apply_preset(sc, preset)


def _runner_options(options: dict) -> dict:
    opts = dict(options)
    if opts.pop("runtime", None) == "per-robot":
        from gbp_gtsam.runtime.local import PerRobotSimulator

        opts["simulator"] = lambda config, field=None, bounds=None: PerRobotSimulator(
            config, field, bounds=bounds
        )
    return opts


def fingerprint(name, overrides, steps, preset, options) -> tuple[str, int]:
    """The digest of one run's record and how many robots it had."""
    runner = ScenarioRunner(_scenario(name, overrides, preset), **_runner_options(options))
    rec = runner.run(steps=steps)
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(rec.times).tobytes())
    h.update(np.ascontiguousarray(rec.positions).tobytes())
    h.update(np.ascontiguousarray(rec.velocities).tobytes())
    if rec.gaps:  # (only where recorded: the other digests stay what they were)
        h.update(np.asarray(rec.gaps, dtype=float).tobytes())
        h.update(np.asarray(rec.gaps_velocity, dtype=float).tobytes())
    return h.hexdigest(), int(rec.positions.shape[1])


def metrics_fingerprint(name, overrides, steps, preset, options) -> str:
    """The digest of the run's ``metrics.json`` without :data:`VOLATILE` fields."""
    sc = _scenario(name, overrides, preset)
    opts = _runner_options(options)
    with tempfile.TemporaryDirectory() as out:
        run_scenario(
            sc,
            out,
            steps=steps,
            progress=False,
            solver=opts.pop("solver", None),
            record_gap=opts.pop("record_gap", None),
            simulator=opts.pop("simulator", None),
            planner=opts or None,
        )
        metrics = json.loads(Path(out, "metrics.json").read_text(encoding="utf-8"))
    for k in VOLATILE:
        metrics.pop(k, None)
    text = json.dumps(metrics, indent=1, sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", metavar="FILE", help="store the fingerprints in FILE")
    group.add_argument("--check", metavar="FILE", help="compare against FILE")
    ap.add_argument("--only", nargs="*", default=None, help="labels to run (default: all)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")  # (robots flagged by the guard warn; the hash decides)
    cases = [c for c in CASES if args.only is None or c[0] in args.only]
    found = {}
    for label, name, overrides, steps, preset, options in cases:
        t0 = time.perf_counter()
        digest, robots = fingerprint(name, overrides, steps, preset, options)
        found[label] = digest
        print(f"{label:22s} robots {robots:3d}  {time.perf_counter() - t0:6.1f} s  {digest[:16]}")
        if label in METRICS_CASES:
            t0 = time.perf_counter()
            digest = metrics_fingerprint(name, overrides, steps, preset, options)
            found[f"{label}:metrics"] = digest
            print(f"{label + ':metrics':22s}             {time.perf_counter() - t0:6.1f} s  "
                  f"{digest[:16]}")
        sys.stdout.flush()
    if args.write:
        with open(args.write, "w") as f:
            json.dump(found, f, indent=1, sort_keys=True)
            f.write("\n")
        return 0
    with open(args.check) as f:
        before = json.load(f)
    changed = [k for k in found if before.get(k) != found[k]]
    missing = [k for k in before if k not in found and (args.only is None)]
    for k in changed:
        print(f"CHANGED: {k}")
    for k in missing:
        print(f"MISSING: {k} (in {args.check}, not run)")
    bad = len(changed) + len(missing)
    print("byte-identical" if not bad else f"{bad} of {len(found)} changed or missing")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
