"""How early must a tracking factor switch segment for path tracking to keep the junction's
crossing moving? A dose-response check of the reading in docs/results/README.md.

The experiment replaces the tracking factor's switch rule by "move to the next segment once
the variable's projection on the current one is within ``early`` m of its end, or past it"
(``early = r_switch = 1`` m is the default rule ``projection_or_passed``; ``early = 0`` is
"only once past the end", the passed half of the former default ``radius_or_passed``) and
runs the junction with path tracking, 300 robots at 2 /s for 150 s.

    python docs/results/switch_window_check.py [--early 0 0.5 1] [--seeds 0]
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

from gbp_gtsam.factors.tracking import TrackingFactor
from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import ScenarioRunner, robot_status

sys.path.insert(0, str(Path(__file__).parent))
from junction_crossing_check import crossing  # noqa: E402


def switch_within(early: float):
    """An ``advance`` that switches once the projection is within ``early`` m of the end."""

    def advance(self, xs, params):
        x = np.asarray(xs[0], dtype=float)
        path, seg = self._indices(params["path"], params["segment"])
        start, end = self.table[path, seg], self.table[path, seg + 1]
        vec = end - start
        length = np.linalg.norm(vec, axis=1)
        along = np.einsum("bi,bi->b", x[:, :2] - start, vec) / length
        can = seg + 1 <= self.lengths[path] - 2
        return {"path": path, "segment": np.where((along > length - early) & can, seg + 1, seg)}

    return advance


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--early", type=float, nargs="+", default=[0.0, 0.5, 1.0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    original = TrackingFactor.advance
    print("| switch within (m) | seed | arrived / spawned | crossing speed m/s | "
          "robots in crossing |")
    print("|---|---|---|---|---|")
    for early in args.early:
        TrackingFactor.advance = switch_within(early)
        try:
            for seed in args.seeds:
                sc = load_scenario("junction").replace(
                    mode="pt", seed=seed, duration=150.0, robots__count=300
                )
                runner = ScenarioRunner(sc)
                runner.run()
                status = robot_status(runner)
                speed, occupancy = crossing(runner)
                arrived = sum(s.arrived for s in status)
                print(f"| {early:g} | {seed} | {arrived} / {len(status)} | {speed:.2f} | "
                      f"{occupancy:.1f} |", flush=True)
        finally:
            TrackingFactor.advance = original


if __name__ == "__main__":
    main()
