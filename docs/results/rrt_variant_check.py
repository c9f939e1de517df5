"""Table I's collaborative RRT* rows with an RRT* like magics' (the paper's simulator): does
the planner explain why our PT RRT* runs have no inter-robot collisions where the paper
has 11.9 per run?

magics' RRT* stops at its first solution, checks its nodes only (a step of 5 m) with a
collision radius of 3 m for robots of 2 m, and its smoothing checks points a step apart
(reference notes; its `rrt` config). Here: ``[rrtstar]`` first_solution, step 5,
check_spacing 5, margin 1 (variant "magics"), each option alone, and the factor
strengths of magics' published config (σ_i = σ_o = 0.01, safety multiplier 4) where they
differ from the paper's text. Cases are Table I's
(`experiment table1 --full`: 100 robots of radius 2 m, 300 s, the paper's seeds); records
go to OUT (resumable: a second start skips the finished runs).

    python docs/results/rrt_variant_check.py --out runs/rrt-variants [--variants magics]
        [--workers 2] [--seeds 0 31 227 252 805]
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from gbp_gtsam.scenarios.studies import Case, run_case, run_sweep

VARIANTS = {
    "ours": {},
    "magics": {
        "rrtstar__first_solution": True,
        "rrtstar__step": 5.0,
        "rrtstar__check_spacing": 5.0,
        "rrtstar__margin": 1.0,
    },
    "first_solution": {"rrtstar__first_solution": True},
    "node_checks": {"rrtstar__step": 5.0, "rrtstar__check_spacing": 5.0},
    # magics' "Collaborative GP" config file, where it differs from the paper's text
    # (σ_i = σ_o = 1e-3 for the complex runs): σ_i = σ_o = 0.01, safety multiplier 4
    "sigma_0.01": {"planning__sigma_inter_robot": 0.01, "planning__sigma_obstacle": 0.01},
    "magics_config": {
        "rrtstar__first_solution": True,
        "rrtstar__step": 5.0,
        "rrtstar__check_spacing": 5.0,
        "rrtstar__margin": 1.0,
        "planning__sigma_inter_robot": 0.01,
        "planning__sigma_obstacle": 0.01,
        "planning__safety_multiplier": 4.0,
    },
}


def cases(variants: list[str], seeds: list[int], modes: list[str]) -> list[Case]:
    out = []
    for v in variants:
        for mode in modes:
            params = {
                "scenario": "complex",
                "mode": mode,
                "planner": "rrtstar",
                "duration": 300.0,
                "robots__count": 100,
                "robots__radius": 2.0,
                **VARIANTS[v],
                "tags": {"variant": v},
            }
            out += [Case(f"rrt-{v}-{mode}-s{s}", params, s) for s in seeds]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--variants", nargs="+", default=["magics"], choices=list(VARIANTS))
    ap.add_argument("--modes", nargs="+", default=["wt", "pt"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 31, 227, 252, 805])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    records = run_sweep(
        cases(args.variants, args.seeds, args.modes), run_case, args.out, workers=args.workers
    )
    print("| variant | mode | seed | status | inter-robot | environment | PPD (magics) "
          "| arrived | spawned | max speed (m/s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows: dict[tuple[str, str], list[dict]] = {}
    for r in records:
        c, res = r["case"], r.get("result") or {}
        v, mode = c["params"]["tags"]["variant"], c["params"]["mode"]
        flagged = "flagged" in res
        rows.setdefault((v, mode), []).append({**res, "flagged": flagged})
        print(
            f"| {v} | {mode} | {c['seed']} | {'flagged' if flagged else r['status']} | "
            f"{res.get('inter_robot_collisions')} | {res.get('environment_collisions')} | "
            f"{res.get('ppd_magics_mean', float('nan')):.2f} | {res.get('robots_arrived')} | "
            f"{res.get('robots')} | {res.get('max_speed', float('nan')):.1f} |"
        )
    print()
    print("| variant | mode | runs (unflagged) | inter-robot per run | environment per run "
          "| PPD (magics) |")
    print("|---|---|---|---|---|---|")
    for (v, mode), rs in rows.items():
        ok = [x for x in rs if not x["flagged"]]
        col = [x["inter_robot_collisions"] for x in ok]
        env = [x["environment_collisions"] for x in ok]
        ppd = [x["ppd_magics_mean"] for x in ok]
        print(
            f"| {v} | {mode} | {len(ok)} of {len(rs)} | {np.mean(col):.1f} ± "
            f"{np.std(col, ddof=1) if len(col) > 1 else 0:.1f} | {np.mean(env):.1f} | "
            f"{np.mean(ppd):.2f} |"
        )


if __name__ == "__main__":
    main()
