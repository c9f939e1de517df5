"""RRT*'s magics-like options (first solution, sparse edge checks, a planning margin) and
the ``[rrtstar]`` scenario section that sets them."""

from __future__ import annotations

import numpy as np
import pytest

from gbp_gtsam.scenarios.config.scenario import ScenarioError, load_scenario
from gbp_gtsam.scenarios.world import Map
from gbp_gtsam.scenarios.world.planners import RRTStar
from gbp_gtsam.scenarios.world.planners.rrt_star import edges_clear

BOX = Map.open((-20, 20, -20, 20), boxes=[(-2, 2, -2, 2)])  # a 4 m square at the centre


def test_sparse_checks_see_only_their_points():
    """A segment 0.5 m above the box, clearance 1 m: blocked for the exact check; clear
    when checked at its ends only (they are far from the box); blocked again at a spacing
    fine enough to land a point above the box."""
    a, b = np.array([[-10.0, 2.5]]), np.array([[10.0, 2.5]])
    assert not BOX.segment_clear(a, b, 1.0)[0]
    assert edges_clear(BOX, a, b, 1.0, spacing=25.0)[0]  # ends only
    assert not edges_clear(BOX, a, b, 1.0, spacing=1.0)[0]
    # far from the box every variant agrees
    a2, b2 = np.array([[-10.0, 8.0]]), np.array([[10.0, 8.0]])
    assert BOX.segment_clear(a2, b2, 1.0)[0] and edges_clear(BOX, a2, b2, 1.0, 1.0)[0]


def test_sparse_check_points_are_at_most_spacing_apart():
    """Edges of lengths 0, 3 and 10 m, spacing 4: checked at 1, 2 and 4 points (pieces of
    at most 4 m); a box between two of a long edge's points is missed, one on a point is
    found."""
    a = np.array([[0.0, 10.0], [0.0, 10.0], [-5.0, 10.0]])
    b = np.array([[0.0, 10.0], [3.0, 10.0], [5.0, 10.0]])
    assert edges_clear(BOX, a, b, 1.0, 4.0).all()
    # a thin wall at x = 1.0 across y = 10: the 10 m edge's points are x = -5, -5/3, 5/3, 5
    wall = Map.open((-20, 20, -20, 20), boxes=[(0.9, 1.1, 9.0, 11.0)])
    assert edges_clear(wall, a[2:], b[2:], 0.5, 4.0)[0]  # (the nearest point is 0.57 m off)
    assert not edges_clear(wall, a[2:], b[2:], 0.5, None)[0]
    with pytest.raises(ValueError, match="check_spacing = 0"):
        RRTStar(check_spacing=0.0)


def test_first_solution_stops_at_the_first_goal_connection():
    world = Map.complex()
    ends = world.dead_ends()
    rng = np.random.default_rng(3)
    first = RRTStar(max_iterations=3000, first_solution=True)
    res = first.solve(ends[0], ends[8], world, rng, 2.0)
    assert res.iterations == res.first_solution > 0
    full = RRTStar(max_iterations=3000).solve(
        ends[0], ends[8], world, np.random.default_rng(3), 2.0
    )
    assert full.iterations == 3000 and full.first_solution == res.first_solution
    assert full.raw_cost <= res.raw_cost + 1e-9  # the same tree, improved further


def test_the_scenario_section_reaches_the_planner_and_its_clearance():
    sc = load_scenario("complex").replace(
        planner="rrtstar", robots__radius=2.0, robots__count=4, duration=8.0,
        rrtstar__margin=1.0, rrtstar__step=5.0, rrtstar__first_solution=True,
    )
    assert sc.planning_clearance() == 3.0
    assert sc.to_dict()["rrtstar"]["margin"] == 1.0
    from gbp_gtsam.scenarios.runs.runner import ScenarioRunner

    runner = ScenarioRunner(sc, None, None)
    assert (runner.planner.step, runner.planner.first_solution) == (5.0, True)
    runner.run(5, None, False)
    assert runner.paths
    for path in runner.paths.values():
        # every edge keeps the radius plus the margin (the exact check, default spacing)
        assert sc.map.segment_clear(path[:-1], path[1:], 3.0 - 1e-9).all()
    assert load_scenario("junction").replace(rrtstar__margin=1.0).planning_clearance() == 1.0


@pytest.mark.parametrize(
    "key, value, match",
    [
        ("rrtstar__check_spacing", 0.0, "rrtstar.check_spacing = 0"),
        ("rrtstar__margin", -1.0, "rrtstar.margin = -1"),
        ("rrtstar__iterations", 0, "rrtstar.iterations = 0"),
        ("rrtstar__budget", 5, "rrtstar.budget"),
    ],
)
def test_bad_rrtstar_values_are_named(key, value, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario("complex").replace(**{key: value})
