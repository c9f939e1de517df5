"""How closely the shipped ``comms_failure_circle`` obstacles match magics' image: on a grid
of points over the obstacles, the points where our polygons and magics' inside tests (as
transcribed by ``tests/scenarios/config/test_comms_failure_circle.py``) disagree, those of
them outside a 1 cm band at the edges, and the disagreement of the map mirrored in y.

    python docs/results/comms_circle_grid_check.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "tests" / "scenarios" / "config")]

from test_comms_failure_circle import magics_black  # noqa: E402

from gbp_gtsam.scenarios.config.scenario import load_scenario  # noqa: E402


def main() -> None:
    sc = load_scenario("comms_failure_circle")
    for step in (0.05, 0.1):
        xs = np.arange(-45.0, 45.0, step) + step / 2
        gx, gy = np.meshgrid(xs, xs)
        pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
        ours = sc.map.obstacle_distance(pts) == 0.0
        theirs = magics_black(pts)
        mirrored = magics_black(pts * np.array([1.0, -1.0]))
        edge = np.abs(sc.map.clearance(pts)) < 0.01
        print(f"grid {step:g} m: {pts.shape[0]:,} points, disagree "
              f"{np.count_nonzero(ours != theirs)} (outside the 1 cm band "
              f"{np.count_nonzero((ours != theirs) & ~edge)}), mirrored in y "
              f"{np.count_nonzero(ours != mirrored):,}; magics black {np.count_nonzero(theirs):,}")


if __name__ == "__main__":
    main()
