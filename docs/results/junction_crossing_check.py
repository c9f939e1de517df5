"""Why path tracking gridlocked the junction: the crossing's speed and occupancy per variant.

Each variant runs the junction (2 robots/s) with 300 robots for 150 s per seed and reports
the robots that arrived, the mean speed of the robots inside the 16 m x 16 m crossing and
how many are in it on average (the first 150 s), and the wall time. A slow, crowded
crossing is what turns into the gridlock of the 1,200-robot runs.

    python docs/results/junction_crossing_check.py [--robots 300] [--duration 150] [--seeds 0 1]

or the same two measures from a run's results folder, up to ``--until`` seconds:

    python docs/results/junction_crossing_check.py --from-run DIR [--until 200]
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import ScenarioRunner, robot_status

#: name -> (mode, Scenario.replace changes)
VARIANTS = {
    "WT": ("wt", {}),
    "WT, lanes spread 5 m": ("wt", {"robots__lane_spread": 5.0}),
    "PT, switch radius_or_passed": ("pt", {"tracking__tracking_switch": "radius_or_passed"}),
    "PT, switch radius (paper)": ("pt", {"tracking__tracking_switch": "radius"}),
    "PT, switch projection (magics)": ("pt", {"tracking__tracking_switch": "projection"}),
    "PT, radius_or_passed, spread 5 m": (
        "pt",
        {"tracking__tracking_switch": "radius_or_passed", "robots__lane_spread": 5.0},
    ),
    "PT, projection, spread 5 m": (
        "pt",
        {"tracking__tracking_switch": "projection", "robots__lane_spread": 5.0},
    ),
}


def crossing(runner: ScenarioRunner, half: float = 8.0) -> tuple[float, float]:
    """Mean speed (m/s) of the robots inside ``|x|, |y| < half`` and their mean number."""
    rec = runner.record()
    p, v = rec.positions, rec.velocities
    inside = (np.abs(p[..., 0]) < half) & (np.abs(p[..., 1]) < half)
    speed = np.linalg.norm(v, axis=2)
    return float(np.nanmean(speed[inside])), float(inside.sum(axis=1).mean())


def crossing_from_file(run: str, until: float, half: float = 8.0) -> tuple[float, float]:
    """:func:`crossing` from ``run``'s ``trajectories.csv`` (rows ``t, robot, x, y, vx, vy``),
    over the timesteps up to ``until`` s."""
    rows = []
    with open(Path(run) / "trajectories.csv") as f:
        next(f)
        for line in f:
            if float(line[: line.index(",")]) > until:
                break
            rows.append(line)
    a = np.loadtxt(rows, delimiter=",", ndmin=2)
    inside = (np.abs(a[:, 2]) < half) & (np.abs(a[:, 3]) < half)
    speed = np.hypot(a[:, 4], a[:, 5])
    steps = len(np.unique(a[:, 0]))
    return float(speed[inside].mean()), float(inside.sum() / steps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=300)
    ap.add_argument("--duration", type=float, default=150.0)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--only", nargs="*", help="variant names (default: all)")
    ap.add_argument("--from-run", help="a run's results folder instead of new runs")
    ap.add_argument("--until", type=float, default=200.0, help="with --from-run: up to (s)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    if args.from_run:
        speed, occupancy = crossing_from_file(args.from_run, args.until)
        print(f"{args.from_run}: t <= {args.until:g} s: crossing speed {speed:.2f} m/s, "
              f"{occupancy:.1f} robots in the crossing on average")
        return
    print("| variant | seed | arrived / spawned | queued | crossing speed m/s | "
          "robots in crossing | wall s |")
    print("|---|---|---|---|---|---|---|")
    for name, (mode, changes) in VARIANTS.items():
        if args.only and name not in args.only:
            continue
        for seed in args.seeds:
            sc = load_scenario("junction").replace(
                mode=mode, seed=seed, duration=args.duration, robots__count=args.robots,
                **changes,
            )
            t0 = time.perf_counter()
            runner = ScenarioRunner(sc)
            runner.run()
            wall = time.perf_counter() - t0
            status = robot_status(runner)
            arrived = sum(s.arrived for s in status)
            speed, occupancy = crossing(runner)
            print(f"| {name} | {seed} | {arrived} / {len(status)} | {len(runner.pending)} | "
                  f"{speed:.2f} | {occupancy:.1f} | {wall:.0f} |", flush=True)


if __name__ == "__main__":
    main()
