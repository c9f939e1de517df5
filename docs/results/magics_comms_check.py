"""Environment collisions under radio failure in magics' own comms-failure scenario.

magics' "Communications Failure Experiment" is not the junction but 21 robots crossing a 50 m
circle among six obstacles (the shipped ``comms_failure_circle`` scenario: its file says how
each obstacle, the radius and the horizon were taken from magics' config). This sweeps the
radio failure probability γ with each obstacle potential, the same seeds, and counts per run
the environment and inter-robot collisions, the robots arrived (within their radius of the
antipode) and the PPD:

* ``sdf``: ours (the scenario as shipped, ``planning.obstacle_field = "sdf"``);
* ``blurred``: magics' potential for this map, ``planning.obstacle_field = "blurred_image"``:
  a Gaussian blur of σ = 1 m cut at 2σ (blur 0.005 of the 200 m tile: 2.5 pixels of its
  500-pixel image) on the obstacles dilated by 1.3 m (magics' expansion 0.01 of the tile
  moves the sides of its squares out by 1.41 m, of its rectangle by 1 m and of its triangles
  by 1.05–1.56 m; 1.3 m is the mean over the 22 sides), read at the robot's centre.

Records go to OUT (resumable); ``--report`` prints the table and ``--csv`` writes one line
per run, from records already made. A run the simulator flagged (a robot's state not
physical, e.g. faster than 3 v_target) is listed by its seed and left out of the columns.

    python docs/results/magics_comms_check.py --out runs/magics-comms [--seeds 0 1 2]
        [--gammas 0 0.1 ... 0.7] [--fields sdf blurred] [--workers 2]
    python docs/results/magics_comms_check.py --out - --report DIR [DIR ...] [--csv FILE]
    python docs/results/magics_comms_check.py --out - --profile
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from gbp_gtsam.scenarios.studies import Case, load_results, run_case, run_sweep
from gbp_gtsam.scenarios.studies.writers import write_csv as write_csv_rows

SCENARIO = "comms_failure_circle"

#: the potentials compared: name -> scenario overrides
FIELDS: dict[str, dict[str, Any]] = {
    "sdf": {"planning__obstacle_field": "sdf"},
    "blurred": {
        "planning__obstacle_field": "blurred_image",
        "planning__obstacle_blur": 1.0,
        "planning__obstacle_blur_support": 2.0,
        "planning__obstacle_expansion": 1.3,
    },
}

GAMMAS = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]

#: the per-run columns of the CSV: (header, result key)
COLUMNS = [
    ("environment_collisions", "environment_collisions"),
    ("inter_robot_collisions", "inter_robot_collisions"),
    ("robots_arrived", "robots_arrived"),
    ("ppd_magics_mean_m", "ppd_magics_mean"),
    ("steps", "steps"),
    ("wall_time_per_step_s", "wall_time_per_step_s"),
]


def cases(fields: list[str], gammas: list[float], seeds: list[int]) -> list[Case]:
    out = []  # (seed by seed, the potentials side by side: a stopped sweep still compares)
    for s in seeds:
        for g in gammas:
            for name in fields:
                p = {"scenario": SCENARIO, "planning__comms_failure": float(g), **FIELDS[name]}
                out.append(Case(f"circle-{name}-g{g:.2f}-s{s}", p, s))
    return out


def field_name(params: dict[str, Any]) -> str:
    from potential_profile import potential_of

    return potential_of(params, FIELDS)


def rows(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One dict per run: potential, γ, seed and the result's metrics, sorted."""
    out = []
    for r in records:
        p, res = r["case"]["params"], r.get("result") or {}
        row = {"potential": field_name(p), "gamma": p["planning__comms_failure"],
               "seed": r["case"]["seed"], "flagged": "flagged" in res}
        row.update({h: res.get(k) for h, k in COLUMNS})
        reasons = res.get("reasons") or {}
        row["deadlocked_or_stalled"] = reasons.get("deadlocked", 0) + reasons.get("stalled", 0)
        out.append(row)
    return sorted(out, key=lambda x: (x["potential"], x["gamma"], x["seed"]))


def _ms(vals: list[float]) -> str:
    a = np.asarray(vals, float)
    if a.size == 0:
        return "-"
    return f"{a.mean():.1f} ± {a.std(ddof=1) if a.size > 1 else 0.0:.1f}"


def _ppd(rs: list[dict[str, Any]]) -> str:
    vals = [x["ppd_magics_mean_m"] for x in rs if x["ppd_magics_mean_m"] is not None]
    return f"{np.mean(vals):.2f}" if vals else "-"


def table(runs: list[dict[str, Any]]) -> str:
    groups: dict[tuple[str, float], list[dict[str, Any]]] = {}
    for x in runs:
        groups.setdefault((x["potential"], x["gamma"]), []).append(x)
    lines = [
        "| potential | γ | runs | flagged (seeds) | environment collisions per run | mean ± std "
        "| inter-robot per run | arrived per run (of 21) | deadlocked + stalled "
        "| PPD (magics' formula, mean) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (name, g), every in sorted(groups.items()):
        rs = [x for x in every if not x["flagged"]]  # a flagged run is listed, not counted
        flagged = [str(x["seed"]) for x in every if x["flagged"]]
        env = [x["environment_collisions"] for x in rs]
        lines.append(
            f"| {name} | {g:g} | {len(rs)} | {', '.join(flagged) or '-'} | "
            f"{', '.join(str(v) for v in env)} | {_ms(env)} | "
            f"{', '.join(str(x['inter_robot_collisions']) for x in rs)} | "
            f"{', '.join(str(x['robots_arrived']) for x in rs)} | "
            f"{', '.join(str(x['deadlocked_or_stalled']) for x in rs)} | "
            f"{_ppd(rs)} |"
        )
    return "\n".join(lines)


def write_csv(runs: list[dict[str, Any]], path: Path) -> None:
    head = ["potential", "gamma", "seed", *[h for h, _ in COLUMNS], "deadlocked_or_stalled",
            "flagged"]
    write_csv_rows(path, [{k: x[k] for k in head} for x in runs])


def profile(fields: list[str]) -> str:
    """The potentials across the west side of the largest square (x = 21.288 m, y = -20.25
    m): per distance of the robot's centre from it, ``h`` and the pull ``h·|∂h/∂p|/σ_o²``
    (the size of the obstacle factor's gradient step; the cost is ``h²/2σ_o²``)."""
    from potential_profile import profile_table

    from gbp_gtsam.scenarios.config.scenario import load_scenario

    base = load_scenario(SCENARIO)
    field = base.map.distance_field(base.map_spec.resolution)
    dist = np.array([6.0, 5.0, 4.5, 4.0, 3.5, 3.0, 2.5, 2.0, 1.5, 1.0, 0.5, 0.0, -1.0])
    x = np.zeros((dist.size, 4))
    x[:, 0], x[:, 1] = 21.288 - dist, -20.25
    return profile_table(base, field, fields, FIELDS, x, dist, "side")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--gammas", nargs="+", type=float, default=GAMMAS)
    ap.add_argument("--fields", nargs="+", choices=sorted(FIELDS), default=["sdf", "blurred"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--report", nargs="+", metavar="DIR",
                    help="print the table of the records already in these folders (no runs)")
    ap.add_argument("--profile", action="store_true",
                    help="print the potentials across an obstacle's side and stop (no runs)")
    ap.add_argument("--csv", type=Path, help="with --report: also write one line per run here")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    if args.profile:
        print(profile(args.fields))
        return
    if args.report:
        recs = [r for d in args.report for r in load_results(d)
                if r.get("status") in ("ok", "flagged")]
        runs = rows(recs)
        if args.csv:
            write_csv(runs, args.csv)
        print(table(runs))
        return
    records = run_sweep(cases(args.fields, args.gammas, args.seeds), run_case, args.out,
                        workers=args.workers)
    print(f"{SCENARIO}: 21 robots, 40 s; per run in seed order")
    print()
    print(table(rows([r for r in records if r.get("status") in ("ok", "flagged")])))


if __name__ == "__main__":
    main()
