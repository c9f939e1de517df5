"""Why do radio failures jam the junction under path tracking and not under waypoint
tracking? A dose-response check of one candidate: the tracking factor holds PT robots on
their lane's line, so robots that came too close while their radios were off cannot step
aside. If that is the mechanism, a weaker tracking factor (larger σ_t) jams less often.

The junction of the comms-failure experiment (300 robots at 2 /s, 200 s, γ = 0.3), PT with
σ_t = 0.15 (the paper's), 0.3, 0.6 and 1.5, and WT, over seeds; per run: robots arrived,
deadlocked and stalled (the run's own reasons), inter-robot collisions, PPD. Records go to
OUT (resumable).

    python docs/results/comms_jam_check.py --out runs/comms-jam [--seeds 0 1 2 3 4 5]
        [--sigmas 0.15 0.3 0.6 1.5] [--gamma 0.3] [--workers 2]
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from gbp_gtsam.scenarios.studies import Case, run_case, run_sweep


def cases(sigmas: list[float], seeds: list[int], gamma: float, robots: int) -> list[Case]:
    base = {
        "scenario": "junction",
        "planner": "sp",
        "duration": 200.0,
        "robots__count": robots,
        "planning__comms_failure": gamma,
    }
    out = [Case(f"jam-wt-s{s}", {**base, "mode": "wt"}, s) for s in seeds]
    for sig in sigmas:
        p = {**base, "mode": "pt", "tracking__sigma_tracking": sig}
        out += [Case(f"jam-pt-sigma{sig:g}-s{s}", p, s) for s in seeds]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4, 5])
    ap.add_argument("--sigmas", nargs="+", type=float, default=[0.15, 0.3, 0.6, 1.5])
    ap.add_argument("--gamma", type=float, default=0.3)
    ap.add_argument("--robots", type=int, default=300)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    records = run_sweep(
        cases(args.sigmas, args.seeds, args.gamma, args.robots),
        run_case,
        args.out,
        workers=args.workers,
    )
    groups: dict[str, list[dict]] = {}
    for r in records:
        p = r["case"]["params"]
        key = "WT" if p["mode"] == "wt" else f"PT σ_t = {p['tracking__sigma_tracking']:g}"
        res = r.get("result") or {}
        reasons = res.get("reasons") or {}
        groups.setdefault(key, []).append(
            {
                "seed": r["case"]["seed"],
                "arrived": res.get("robots_arrived"),
                "stuck": reasons.get("deadlocked", 0) + reasons.get("stalled", 0),
                "collisions": res.get("inter_robot_collisions"),
                "ppd": res.get("ppd_magics_mean"),
                "flagged": "flagged" in res,
            }
        )
    print(f"γ = {args.gamma:g}, {args.robots} robots, 200 s; per run in seed order")
    print()
    print("| variant | arrived per run | deadlocked + stalled per run | runs with ≥ 10 stuck "
          "| inter-robot collisions (mean) | PPD (mean, m) |")
    print("|---|---|---|---|---|---|")
    for key, rs in groups.items():
        rs.sort(key=lambda x: x["seed"])
        jams = sum(x["stuck"] >= 10 for x in rs)
        print(
            f"| {key} | {', '.join(str(x['arrived']) for x in rs)} | "
            f"{', '.join(str(x['stuck']) for x in rs)} | {jams} of {len(rs)} | "
            f"{np.mean([x['collisions'] for x in rs]):.1f} | "
            f"{np.mean([x['ppd'] for x in rs]):.2f} |"
        )


if __name__ == "__main__":
    main()
