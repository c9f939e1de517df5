"""The flagged WT RRT* run of Table I (seed 252, robot 7 at 24.8 m/s): is it the other
robots, or the robot alone at a wall corner?

Robot 7 of `gbp-gtsam run complex --mode wt --planner rrtstar --robots 100 --seed 252
--duration 300 --set robots.radius=2 --out DIR --accept-flagged` spawned at t = 14 s with no
other robot within 25 m when it was flagged (its `trajectories.csv`); its RRT* path
(`paths.json`, rounded to 0.1 mm) is replayed here with the robot alone, in the same
scenario, under the paper's σ_o = 1e-3 and under variations: larger σ_o, message damping.
Per variant: the robot's top speed, the plan's top speed (any horizon variable), and the
plan's deepest point inside a wall (negative clearance, m) over 6 s.

    python docs/results/lone_corner_check.py
"""

from __future__ import annotations

import warnings

import numpy as np

from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import build_team

PATH = np.array(
    [
        [-35.25, -75.0], [-34.0796, -56.3929], [-29.6625, -50.0883], [-17.9855, -46.1185],
        [-14.05, -42.1021], [-9.7107, 43.8527], [-2.5626, 48.6702], [31.2409, 52.6924],
        [35.132, 57.4516], [39.75, 75.0],
    ]
)
VARIANTS = {
    "the paper's σ_o = 1e-3 (Table I)": {},
    "σ_o = 2e-3": {"planning__sigma_obstacle": 0.002},
    "σ_o = 5e-3 (the default elsewhere)": {"planning__sigma_obstacle": 0.005},
    "σ_o = 1e-3, damping 0.5": {"planning__damping": 0.5},
}


def main() -> None:
    warnings.simplefilter("ignore")
    print("| variant | robot top speed (m/s) | plan top speed (m/s) | plan's deepest point "
          "in a wall (m) | flagged |")
    print("|---|---|---|---|---|")
    for name, changes in VARIANTS.items():
        sc = load_scenario("complex").replace(
            mode="wt", planner="rrtstar", robots__radius=2.0, seed=252, **changes
        )
        _, _, sim = build_team(sc)
        sim.spawn(PATH[0], PATH[-1], path=PATH)
        v = plan = 0.0
        depth = np.inf
        for _ in range(60):
            sim.step()
            r = sim.robots[0]
            v = max(v, float(np.hypot(*r.state[2:])))
            plan = max(plan, float(np.max(np.hypot(r.mean[:, 2], r.mean[:, 3]))))
            depth = min(depth, float(sc.map.clearance(r.mean[:, :2]).min()))
        flagged = "yes" if sim.guard.flagged else "no"
        print(f"| {name} | {v:.1f} | {plan:.1f} | {min(depth, 0.0):.2f} | {flagged} |")


if __name__ == "__main__":
    main()
