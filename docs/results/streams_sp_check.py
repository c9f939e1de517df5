"""Table I's collaborative SP rows with the paper's own routes: magics' 19 hand-written
robot streams of its "Collaborative Complex" scenario (the paper's SP runs) instead of our
structured planner's lanes. Does the route decide WT SP's path deviation (ours 1.09 m,
the paper's 0.64)?

The scenario is the shipped ``complex_streams`` (magics' map for that scenario, its 19
streams of 10 robots of radius 1 m, due at delay + k · period, finishing by magics' rule;
v_target 7 m/s as Table I). Variants on the streams: ``streams`` (σ_i = σ_o = 0.005,
magics' config file), ``streams_sigma_1e-3`` (the paper's printed 10⁻³, Table I's value),
``streams_v5`` (magics' config's v_target 5 m/s) and ``streams_magics_config`` (also its
safety multiplier 3), ``streams_no_leash`` (the horizon state never waits, as magics'),
``streams_moving_start`` (robots spawn at v_target toward their first waypoint),
``streams_magics_horizon`` (magics' horizon: ``floor(v_target · T)`` time units of
``t0 = r / (2 v_target)``, i.e. ``T · r / 2`` = 2.5 s for these 1 m robots, where ours is
``floor(T / t0)`` units, 5 s) and ``streams_magics_horizon_v5`` (that horizon at magics'
config speed, 5 m/s: its config as it runs); on our lanes (Table I's SP case): ``lanes``
(as Table I), ``lanes_sigma_0.005``, ``lanes_v5`` and ``lanes_magics_horizon``. 300 s,
WT and PT, the paper's five seeds (the streams draw nothing at random: their five seeds
give one run five times); records go to OUT (resumable: a second start skips the finished runs).

    python docs/results/streams_sp_check.py --out runs/streams-sp [--variants streams]
        [--modes wt pt] [--seeds 0 31 227 252 805] [--workers 2]
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from gbp_gtsam.scenarios.studies import Case, run_case, run_sweep

#: the streams' scenario, and Table I's collaborative SP case on our lanes (``complex``,
#: ``experiment table1 --full``: 190 robots of 1 m at 1 /s)
STREAMS = {"scenario": "complex_streams"}
LANES = {"scenario": "complex", "planner": "sp", "robots__count": 190, "robots__radius": 1.0,
         "robots__spawn_rate": 1.0}
SIGMA_1E3 = {"planning__sigma_inter_robot": 1e-3, "planning__sigma_obstacle": 1e-3}
SIGMA_5E3 = {"planning__sigma_inter_robot": 5e-3, "planning__sigma_obstacle": 5e-3}
VARIANTS: dict[str, dict[str, object]] = {
    "streams": STREAMS,  # σ_i = σ_o = 0.005 (the file's)
    "streams_sigma_1e-3": {**STREAMS, **SIGMA_1E3},
    "streams_v5": {**STREAMS, "robots__v_target": 5.0},
    "streams_magics_config": {**STREAMS, "robots__v_target": 5.0,
                              "planning__safety_multiplier": 3.0},
    "streams_no_leash": {**STREAMS, "planning__horizon_leash": 0.0},  # magics: no leash
    # magics' spawner gives a robot v_target toward its first waypoint (ours: at rest)
    "streams_moving_start": {**STREAMS, "planning__start_at_rest": False},
    # magics counts the horizon as floor(v_target · T) units of t0 = r / (2 v_target):
    # T · r / 2 seconds, 2.5 s for 1 m robots (ours: floor(T / t0) units, T = 5 s)
    "streams_magics_horizon": {**STREAMS, "planning__horizon": 2.5},
    "streams_magics_horizon_v5": {**STREAMS, "planning__horizon": 2.5, "robots__v_target": 5.0},
    "lanes": {**LANES, **SIGMA_1E3},  # Table I's SP rows as they are
    "lanes_sigma_0.005": {**LANES, **SIGMA_5E3},
    "lanes_v5": {**LANES, **SIGMA_1E3, "robots__v_target": 5.0},
    "lanes_magics_horizon": {**LANES, **SIGMA_1E3, "planning__horizon": 2.5},
}


def cases(variants: list[str], seeds: list[int], modes: list[str]) -> list[Case]:
    out = []
    for v in variants:
        for mode in modes:
            params = {
                "mode": mode,
                "duration": 300.0,
                **VARIANTS[v],
                "tags": {"variant": v},
            }
            out += [Case(f"streams-{v}-{mode}-s{s}", params, s) for s in seeds]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--variants", nargs="+", default=["streams"], choices=list(VARIANTS))
    ap.add_argument("--modes", nargs="+", default=["wt", "pt"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 31, 227, 252, 805])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    records = run_sweep(
        cases(args.variants, args.seeds, args.modes), run_case, args.out, workers=args.workers
    )
    print("| variant | mode | seed | status | inter-robot | environment | PPD (magics) "
          "| PPD std over robots | arrived | spawned | max speed (m/s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows: dict[tuple[str, str], list[dict]] = {}
    for r in records:
        c, res = r["case"], r.get("result") or {}
        v, mode = c["params"]["tags"]["variant"], c["params"]["mode"]
        flagged = "flagged" in res
        rows.setdefault((v, mode), []).append({**res, "flagged": flagged})
        per_robot = res.get("ppd_magics_per_robot") or [float("nan")]
        print(
            f"| {v} | {mode} | {c['seed']} | {'flagged' if flagged else r['status']} | "
            f"{res.get('inter_robot_collisions')} | {res.get('environment_collisions')} | "
            f"{res.get('ppd_magics_mean', float('nan')):.3f} | "
            f"{np.std(per_robot, ddof=1) if len(per_robot) > 1 else 0.0:.3f} | "
            f"{res.get('robots_arrived')} | {res.get('robots')} | "
            f"{res.get('max_speed', float('nan')):.1f} |"
        )
    print()
    print("| variant | mode | runs (unflagged) | PPD mean over robots of all runs | std | "
          "inter-robot per run | environment per run |")
    print("|---|---|---|---|---|---|---|")
    for (v, mode), rs in rows.items():
        ok = [x for x in rs if not x["flagged"]]
        ppd = np.concatenate([x.get("ppd_magics_per_robot") or [] for x in ok] or [[np.nan]])
        col = [x["inter_robot_collisions"] for x in ok]
        env = [x["environment_collisions"] for x in ok]
        print(
            f"| {v} | {mode} | {len(ok)} of {len(rs)} | {np.mean(ppd):.3f} | "
            f"{np.std(ppd, ddof=1) if ppd.size > 1 else 0:.3f} | {np.mean(col):.1f} | "
            f"{np.mean(env):.1f} |"
        )


if __name__ == "__main__":
    main()
