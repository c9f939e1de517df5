"""Environment collisions under radio failure: our obstacle potential against magics'.

The paper sees environment collisions rise above γ = 0.5 in the junction; with our obstacle
factor (a true signed distance field, ``h = max(0, 1 − d/d_o)`` with ``d`` from the robot's
edge) there are none at any γ. The candidate: magics reads a blurred image instead. This
runs the junction of the comms-failure experiment (300 robots at 2 /s, 200 s, structured
planner) under radio failure with each potential, the same seeds, and counts environment
and inter-robot collisions per run:

* ``sdf``: ours (the default, ``planning.obstacle_field = "sdf"``);
* ``blurred``: magics' junction potential, ``planning.obstacle_field = "blurred_image"``
  with the walls dilated 1.25 m and blurred by a Gaussian of 1 m cut at 2σ (magics'
  Structured Junction, the one-way junction of 2.5 m robots at 15 m/s: 200 pixels on a
  100 m tile, expansion 0.025, blur 0.01), read at the robot's centre, the same σ_o;
* ``blurred-twoway``: the same with the walls dilated 0.5 m, magics' Structured Junction
  Twoway (1 m robots at 5 m/s, the scenario ours is: expansion 0.01; magics' env_to_png
  narrows the corridor by the expansion times the tile, half on each wall).

Records go to OUT (resumable).

    python docs/results/blurred_field_check.py --out runs/blurred [--seeds 0 1]
        [--gammas 0.5 0.6 0.7] [--fields sdf blurred] [--workers 2]
    python docs/results/blurred_field_check.py --out - --profile [--fields ...]
    python docs/results/blurred_field_check.py --out - --report DIR [DIR ...]
"""

from __future__ import annotations

import argparse
import warnings
from typing import Any

import numpy as np

from gbp_gtsam.scenarios.studies import Case, load_results, run_case, run_sweep

#: the potentials compared: name -> scenario overrides
FIELDS: dict[str, dict[str, Any]] = {
    "sdf": {"planning__obstacle_field": "sdf"},
    "blurred": {
        "planning__obstacle_field": "blurred_image",
        "planning__obstacle_blur": 1.0,
        "planning__obstacle_blur_support": 2.0,
        "planning__obstacle_expansion": 1.25,
    },
    "blurred-twoway": {  # magics' Structured Junction Twoway (r = 1 m, 5 m/s, as ours):
        # expansion 0.01 of the 100 m tile narrows the corridor by 1 m, 0.5 m per wall
        "planning__obstacle_field": "blurred_image",
        "planning__obstacle_blur": 1.0,
        "planning__obstacle_blur_support": 2.0,
        "planning__obstacle_expansion": 0.5,
    },
    "blurred-thin": {  # the same blur on the walls as drawn (no dilation)
        "planning__obstacle_field": "blurred_image",
        "planning__obstacle_blur": 1.0,
        "planning__obstacle_blur_support": 2.0,
        "planning__obstacle_expansion": 0.0,
    },
}


def cases(fields: list[str], gammas: list[float], seeds: list[int], robots: int,
          duration: float) -> list[Case]:
    out = []  # (the potentials side by side, so that a stopped sweep still compares them)
    for s in seeds:
        for g in gammas:
            for mode in ("wt", "pt"):
                for name in fields:
                    p = {
                        "scenario": "junction", "planner": "sp", "mode": mode,
                        "robots__count": robots, "duration": duration,
                        "planning__comms_failure": float(g), **FIELDS[name],
                    }
                    out.append(Case(f"field-{name}-{mode}-g{g:.2f}-s{s}", p, s))
    return out


def field_name(params: dict[str, Any]) -> str:
    from potential_profile import potential_of

    return potential_of(params, FIELDS)


def table(records: list[dict[str, Any]]) -> str:
    rows: dict[tuple[str, str, float], list[dict[str, Any]]] = {}
    for r in records:
        p = r["case"]["params"]
        res = r.get("result") or {}
        key = (field_name(p), p["mode"].upper(), p["planning__comms_failure"])
        rows.setdefault(key, []).append({"seed": r["case"]["seed"], **res})
    lines = [
        "| potential | mode | γ | runs | environment collisions per run | inter-robot per run "
        "| arrived per run | PPD (mean, m) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (name, mode, g), rs in sorted(rows.items(), key=lambda kv: (kv[0][2], kv[0][1],
                                                                     kv[0][0])):
        rs.sort(key=lambda x: x["seed"])
        lines.append(
            f"| {name} | {mode} | {g:g} | {len(rs)} | "
            f"{', '.join(str(x.get('environment_collisions')) for x in rs)} | "
            f"{', '.join(str(x.get('inter_robot_collisions')) for x in rs)} | "
            f"{', '.join(str(x.get('robots_arrived')) for x in rs)} | "
            f"{np.mean([x.get('ppd_magics_mean', np.nan) for x in rs]):.2f} |"
        )
    return "\n".join(lines)


def profile(fields: list[str]) -> str:
    """The potentials across a wall of the junction's east arm (the planner's own kinds):
    per distance of the robot's centre from the wall, ``h`` and the pull ``h·|∂h/∂p|/σ_o²``
    (the size of the obstacle factor's gradient step, the cost being ``h²/2σ_o²``)."""
    from potential_profile import profile_table

    from gbp_gtsam.scenarios.config.scenario import load_scenario

    base = load_scenario("junction")
    field = base.map.distance_field(base.map_spec.resolution)
    ys = np.linspace(0.0, 12.0, 12001)  # the wall: where the signed distance crosses 0
    d = field.distance(np.stack([np.full_like(ys, 30.0), ys], axis=1))
    wall = 30.0, float(ys[np.argmax(d <= 0.0)])
    dist = np.array([4.0, 3.5, 3.0, 2.5, 2.0, 1.5, 1.25, 1.0, 0.75, 0.5, 0.0, -0.5, -1.0])
    x = np.zeros((dist.size, 4))
    x[:, 0], x[:, 1] = wall[0], wall[1] - dist
    return profile_table(base, field, fields, FIELDS, x, dist, "wall")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    ap.add_argument("--gammas", nargs="+", type=float, default=[0.5, 0.6, 0.7])
    ap.add_argument("--fields", nargs="+", choices=sorted(FIELDS), default=["sdf", "blurred"])
    ap.add_argument("--robots", type=int, default=300)
    ap.add_argument("--duration", type=float, default=200.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--report", nargs="+", metavar="DIR",
                    help="print the table of the records already in these folders (no runs)")
    ap.add_argument("--profile", action="store_true",
                    help="print the potentials across a wall and stop (no runs)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    if args.profile:
        print(profile(args.fields))
        return
    if args.report:
        recs = [r for d in args.report for r in load_results(d) if r.get("status") == "ok"]
        print(table(recs))
        return
    records = run_sweep(
        cases(args.fields, args.gammas, args.seeds, args.robots, args.duration),
        run_case,
        args.out,
        workers=args.workers,
    )
    print(f"{args.robots} robots, {args.duration:g} s; per run in seed order")
    print()
    print(table(records))


if __name__ == "__main__":
    main()
