"""The comms-failure junction with magics' horizon. magics counts a robot's horizon as
``floor(v_target · T)`` time units of ``t0 = r / (2 v_target)``, i.e. ``T · r / 2``
seconds: the paper's 5 s for its 2 m robots, but 2.5 s for the 1 m robots of its junction
(``Structured Junction Twoway``: r = 1 m, T = 5 s, v = 5 m/s) and of its SP runs. Ours is
``floor(T / t0)`` units, 5 s for every radius. Does the shorter horizon move the junction's
path deviation, collisions and jams?

The junction of the comms-failure experiment (300 robots at 2 /s, 200 s, structured
planner), WT and PT, at the γ given, with ``planning.horizon`` = 5 s (ours, the paper's) and
2.5 s (magics'); per run: robots arrived, deadlocked and stalled (the run's own reasons),
inter-robot and environment collisions, PPD (magics' formula, mean over robots). Records go
to OUT (resumable).

    python docs/results/junction_horizon_check.py --out runs/junction-horizon
        [--gammas 0 0.3 0.6] [--horizons 5 2.5] [--seeds 0] [--workers 1]
"""

from __future__ import annotations

import argparse
import warnings

from gbp_gtsam.scenarios.studies import Case, run_case, run_sweep


def cases(gammas: list[float], horizons: list[float], seeds: list[int], robots: int) -> list[Case]:
    out = []
    for g in gammas:
        for mode in ("wt", "pt"):
            for h in horizons:
                params = {
                    "scenario": "junction",
                    "planner": "sp",
                    "mode": mode,
                    "duration": 200.0,
                    "robots__count": robots,
                    "planning__comms_failure": float(g),
                    "planning__horizon": float(h),
                }
                out += [Case(f"horizon-{mode}-g{g:.2f}-T{h:g}-s{s}", params, s) for s in seeds]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--gammas", nargs="+", type=float, default=[0.0, 0.3, 0.6])
    ap.add_argument("--horizons", nargs="+", type=float, default=[5.0, 2.5])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0])
    ap.add_argument("--robots", type=int, default=300)
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    records = run_sweep(
        cases(args.gammas, args.horizons, args.seeds, args.robots),
        run_case,
        args.out,
        workers=args.workers,
    )
    print(f"{args.robots} robots, 200 s; one line per run")
    print()
    print("| γ | mode | horizon (s) | seed | arrived | deadlocked + stalled | inter-robot "
          "| environment | PPD (mean, m) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in records:
        p, res = r["case"]["params"], r.get("result") or {}
        reasons = res.get("reasons") or {}
        stuck = reasons.get("deadlocked", 0) + reasons.get("stalled", 0)
        ppd = res.get("ppd_magics_mean", float("nan"))
        print(
            f"| {p['planning__comms_failure']:g} | {p['mode'].upper()} | "
            f"{p['planning__horizon']:g} | {r['case']['seed']} | {res.get('robots_arrived')} | "
            f"{stuck} | {res.get('inter_robot_collisions')} | "
            f"{res.get('environment_collisions')} | {ppd:.2f} |"
        )


if __name__ == "__main__":
    main()
