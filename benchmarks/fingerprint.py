"""Trajectory fingerprints: prove a refactor left the planner's arithmetic unchanged.

Runs a fixed set of short scenario runs (every map, both tracking modes, both global
planners, comms failure, damping, the presets) and hashes each run's recorded positions and
velocities bytes. ``--write FILE`` stores the hashes; ``--check FILE`` reruns and compares,
listing every case whose trajectory is no longer byte-identical (exit code 1 if any).

    python benchmarks/fingerprint.py --write /tmp/fp_before.json
    # ... refactor ...
    python benchmarks/fingerprint.py --check /tmp/fp_before.json

The planner is chaotic at the rounding level (two orderings of one sum diverge within a few
hundred timesteps), so only byte equality is evidence of unchanged behaviour.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time

import numpy as np

from gbp_gtsam.scenarios.config import load_scenario
from gbp_gtsam.scenarios.presets import apply_preset
from gbp_gtsam.scenarios.run import ScenarioRunner

#: (label, scenario, scenario overrides, steps, preset, PlannerConfig overrides)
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
]


def fingerprint(name, overrides, steps, preset, planner) -> tuple[str, int]:
    sc = load_scenario(name).replace(**overrides)
    if preset is not None:
        sc = apply_preset(sc, preset)
    runner = ScenarioRunner(sc, **planner)
    rec = runner.run(steps=steps)
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(rec.times).tobytes())
    h.update(np.ascontiguousarray(rec.positions).tobytes())
    h.update(np.ascontiguousarray(rec.velocities).tobytes())
    return h.hexdigest(), int(rec.positions.shape[1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", metavar="FILE", help="store the fingerprints in FILE")
    group.add_argument("--check", metavar="FILE", help="compare against FILE")
    ap.add_argument("--only", nargs="*", default=None, help="labels to run (default: all)")
    args = ap.parse_args(argv)
    cases = [c for c in CASES if args.only is None or c[0] in args.only]
    found = {}
    for label, name, overrides, steps, preset, planner in cases:
        t0 = time.perf_counter()
        digest, robots = fingerprint(name, overrides, steps, preset, planner)
        found[label] = digest
        print(f"{label:22s} robots {robots:3d}  {time.perf_counter() - t0:6.1f} s  {digest[:16]}")
    if args.write:
        with open(args.write, "w") as f:
            json.dump(found, f, indent=1, sort_keys=True)
        return 0
    with open(args.check) as f:
        before = json.load(f)
    changed = [k for k in found if before.get(k) != found[k]]
    for k in changed:
        print(f"CHANGED: {k}")
    print("byte-identical" if not changed else f"{len(changed)} of {len(found)} changed")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
