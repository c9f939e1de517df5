"""What message damping buys the planner: the gap to the joint optimum, PPD, collisions, time.

For each scenario (at sizes where robots meet) and each damping setting, two runs with the
same seed:

* with ``record_gap``: per timestep the largest |GBP − joint LM optimum| of the horizon
  positions (m) and velocities (m/s), the joint optimum being ``solve_lm`` on the graph of
  all robots at that timestep (same factors, one inter-robot factor per pair);
* without it: ms per timestep of the planner alone.

PT runs use the exact tracking Jacobian (``tracking.tracking_jacobian = "exact"``): with the
paper's eq. 5, which is not a derivative, GBP's fixed point is not an optimum of any cost and
the gap cannot vanish (a row with the paper's Jacobian is shown for comparison).

Run from the repository root::

    PYTHONPATH=. python benchmarks/bench_damping.py            # ~10 minutes
    PYTHONPATH=. python benchmarks/bench_damping.py --quick    # ~2 minutes
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import run_scenario
from gbp_gtsam.scenarios.simulation.guard import RobotStateWarning

#: (label, planner settings)
SETTINGS = [
    ("undamped", {}),
    ("α = 0.3 (all)", {"damping": 0.3}),
    ("α = 0.5 (all)", {"damping": 0.5}),
    ("α = 0.5 (inter-robot only)", {"inter_robot_damping": 0.5}),
    ("α = 0.5 (inter-robot + obstacle)", {"inter_robot_damping": 0.5, "obstacle_damping": 0.5}),
]

#: frozen-state iteration counts reported
FROZEN_AT = (10, 25, 50, 100, 200)


def scenarios(quick: bool):
    """(label, scenario, steps) of the paper's scenarios where robots meet."""
    circle = load_scenario("circle").replace(
        robots__count=4, robots__circle_radius=6.0, duration=6.0
    )
    junction = load_scenario("junction").replace(
        mode="pt", robots__count=8 if quick else 16, duration=25.0,
        tracking__tracking_jacobian="exact",
    )
    junction_paper = junction.replace(tracking__tracking_jacobian="paper")
    complex_sp = load_scenario("complex").replace(
        mode="pt", planner="sp", robots__count=6 if quick else 12, duration=25.0,
        tracking__tracking_jacobian="exact",
    )
    out = [("circle, 4 robots on 6 m (local)", circle, 60)]
    n = 120 if quick else 250
    out.append((f"junction PT, {junction.robots.count} robots", junction, n))
    out.append((f"junction PT, {junction.robots.count} robots, paper Jacobian",
                junction_paper, n))
    if not quick:
        out.append((f"complex SP PT, {complex_sp.robots.count} robots", complex_sp, 250))
    return out


def frozen_states(quick: bool):
    """(label, simulator) planner states with robots in contact (see scenarios/frozen.py)."""
    from gbp_gtsam.scenarios.runs import ScenarioRunner

    def state(name, steps, **kw):
        runner = ScenarioRunner(load_scenario(name).replace(**kw), tracking_jacobian="exact")
        runner.start()
        for _ in range(steps):
            runner.step()
        return runner.sim

    out = [
        ("circle: 4 robots meeting on a 6 m circle, t = 1.5 s",
         state("circle", 15, robots__count=4, robots__circle_radius=6.0)),
        ("junction PT: 12 robots, t = 12 s", state("junction", 120, mode="pt", robots__count=12)),
        ("complex SP PT: 10 robots, t = 15 s",
         state("complex", 150, mode="pt", planner="sp", robots__count=10)),
    ]
    if not quick:
        out.append(("complex RRT* PT: 16 robots, t = 20 s",
                    state("complex", 200, mode="pt", planner="rrtstar", robots__count=16)))
    return out


def measure(scenario, steps: int, planner: dict) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotStateWarning)
        t0 = time.process_time()
        plain = run_scenario(scenario, None, steps=steps, progress=False,
                             planner=planner)
        cpu = time.process_time() - t0
        gap = run_scenario(scenario, None, steps=steps, progress=False,
                           record_gap=True, planner=planner)
    gp = np.asarray(gap.gaps or [np.nan])
    gv = np.asarray(gap.gaps_velocity or [np.nan])
    return {
        "gap_mean": float(gp.mean()),
        "gap_median": float(np.median(gp)),
        "gap_max": float(gp.max()),
        "gap_vel_mean": float(gv.mean()),
        "ppd": plain.ppd_magics_mean,
        "collisions": (plain.inter_robot_collisions, plain.environment_collisions),
        "max_speed": plain.max_speed,
        "flagged": plain.robots_flagged,
        "ms": 1000 * cpu / max(plain.steps, 1),
        "steps": plain.steps,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="smaller robot counts, fewer steps")
    args = ap.parse_args()
    from gbp_gtsam.scenarios.studies.frozen import run_frozen

    print("frozen states: largest |GBP - joint LM optimum| of any horizon position (m) after")
    print(f"n iterations (T_I = T_E = n, from zero messages), n = {FROZEN_AT}")
    for label, sim in frozen_states(args.quick):
        print(f"\n{label}")
        for name, planner in SETTINGS:
            fr = run_frozen(sim, max(FROZEN_AT), **planner)
            gaps = "  ".join(f"{fr.position_gap[n - 1]:8.1e}" for n in FROZEN_AT)
            print(f"  {name:34s} {gaps}")
    print("\nin operation (T_I = T_E = 10 per timestep, the state moving):")
    head = (
        f"{'setting':34s} {'gap pos m mean/median/max':>28s} {'gap vel m/s':>11s} "
        f"{'PPD':>6s} {'coll int/env':>12s} {'max v':>6s} {'ms/step':>8s}"
    )
    for label, scenario, steps in scenarios(args.quick):
        print(f"\n{label} ({steps} timesteps, seed {scenario.seed})")
        print(head)
        for name, planner in SETTINGS:
            r = measure(scenario, steps, planner)
            ppd = "–" if r["ppd"] is None else f"{r['ppd']:.3f}"
            flag = f"  ({r['flagged']} flagged)" if r["flagged"] else ""
            print(
                f"{name:34s} {r['gap_mean']:9.2e} {r['gap_median']:9.2e} {r['gap_max']:8.2e} "
                f"{r['gap_vel_mean']:11.2e} {ppd:>6s} "
                f"{r['collisions'][0]:>6d}/{r['collisions'][1]:<5d} {r['max_speed']:6.2f} "
                f"{r['ms']:8.1f}{flag}"
            )


if __name__ == "__main__":
    main()
