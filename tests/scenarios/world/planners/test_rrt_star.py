"""RRT*: collision-free anchored paths, smoothing, rewiring, determinism, failures, and the
magics-like options (first solution, sparse edge checks)."""

from __future__ import annotations

import numpy as np
import pytest

from gbp_gtsam.scenarios.world import (
    Map,
    NoPathFound,
    RRTStar,
    edges_clear,
    path_length,
    shortcut,
)

from .common import CIRCLE, COMPLEX, dense

BOX = Map.open((-20, 20, -20, 20), boxes=[(-2, 2, -2, 2)])  # a 4 m square at the centre


@pytest.fixture(scope="module")
def complex_run():
    ends = COMPLEX.dead_ends()
    start, goal = ends[0], ends[8]
    planner = RRTStar(max_iterations=2500)
    return start, goal, planner.solve(start, goal, COMPLEX, np.random.default_rng(3), 2.0)


def test_rrt_star_path_is_collision_free_and_anchored(complex_run):
    start, goal, res = complex_run
    path = res.path
    np.testing.assert_array_equal(path[0], start)
    np.testing.assert_array_equal(path[-1], goal)
    assert np.all(COMPLEX.clearance(dense(path)) >= 2.0 - 1e-9)
    assert np.all(COMPLEX.clearance(dense(res.raw_path)) >= 2.0 - 1e-9)


def test_rrt_star_smoothing_never_lengthens(complex_run):
    _, _, res = complex_run
    assert res.cost <= res.raw_cost + 1e-9
    assert res.cost == pytest.approx(path_length(res.path))
    assert len(res.path) <= len(res.raw_path)
    np.testing.assert_array_equal(shortcut(res.raw_path, COMPLEX, 2.0), res.path)


def test_rrt_star_keeps_improving_and_propagates_costs(complex_run):
    _, _, res = complex_run
    assert 0 < res.first_solution < res.iterations == 2500
    # every stored cost equals the length along the parent chain (rewiring propagated it)
    for k in range(1, len(res.nodes)):
        p = res.parents[k]
        assert res.costs[k] == pytest.approx(
            res.costs[p] + np.linalg.norm(res.nodes[k] - res.nodes[p]), abs=1e-6
        )


def test_rrt_star_cost_does_not_grow_with_budget():
    start, goal = np.array([-50.0, -50.0]), np.array([50.0, 50.0])
    costs = [
        RRTStar(max_iterations=n, smooth=False)
        .solve(start, goal, CIRCLE, np.random.default_rng(11), 1.0)
        .raw_cost
        for n in (400, 1600)
    ]
    assert costs[1] <= costs[0] + 1e-9


def test_rrt_star_same_seed_same_path_other_seed_differs():
    start, goal = np.array([-50.0, -40.0]), np.array([45.0, 50.0])
    planner = RRTStar(max_iterations=800)
    p1 = planner.plan(start, goal, CIRCLE, np.random.default_rng(5), 2.0)
    p2 = planner.plan(start, goal, CIRCLE, np.random.default_rng(5), 2.0)
    p3 = planner.plan(start, goal, CIRCLE, np.random.default_rng(6), 2.0)
    np.testing.assert_array_equal(p1, p2)
    assert p1.shape != p3.shape or not np.allclose(p1, p3)
    assert np.all(CIRCLE.clearance(dense(p1)) >= 2.0 - 1e-9)


def test_rrt_star_walled_off_goal_raises():
    ring = [(-10, 10, 8, 10), (-10, 10, -10, -8), (-10, -8, -10, 10), (8, 10, -10, 10)]
    world = Map.open((-30, 30, -30, 30), boxes=ring)
    with pytest.raises(NoPathFound) as e:
        RRTStar(max_iterations=300).plan(
            np.array([-25.0, -25.0]), np.array([0.0, 0.0]), world, np.random.default_rng(0), 1.0
        )
    msg = str(e.value)
    assert "(-25.000, -25.000)" in msg and "(0.000, 0.000)" in msg and "300 iterations" in msg
    assert isinstance(e.value, ValueError)


def test_rrt_star_rejects_start_in_collision():
    with pytest.raises(NoPathFound, match="start clearance"):
        RRTStar().plan(np.array([0.0, 0.0]), np.array([50.0, 50.0]), CIRCLE,
                       np.random.default_rng(0), 1.0)


def test_rrt_star_without_free_space_raises():
    # two 2 m square pockets: at clearance 1 only their centres are free (measure zero)
    walls = [(-10, 10, 1, 10), (-10, 10, -10, -1), (-10, -6, -1, 1), (-4, 4, -1, 1), (6, 10, -1, 1)]
    world = Map.open((-10, 10, -10, 10), boxes=walls)
    with pytest.raises(NoPathFound, match="no free space") as e:
        RRTStar(max_iterations=50).plan(
            np.array([-5.0, 0.0]), np.array([5.0, 0.0]), world, np.random.default_rng(0), 1.0
        )
    np.testing.assert_array_equal(e.value.start, [-5.0, 0.0])
    np.testing.assert_array_equal(e.value.goal, [5.0, 0.0])
    narrow = Map.junction(tile_size=20.0, corridor_width=0.2)  # 4 m corridors
    with pytest.raises(NoPathFound, match="start clearance"):
        RRTStar(max_iterations=50).plan(
            np.array([-8.0, 0.0]), np.array([0.0, 8.0]), narrow, np.random.default_rng(0), 2.5
        )


def test_rrt_star_straight_when_visible():
    path = RRTStar().plan(np.array([-50.0, 40.0]), np.array([50.0, 40.0]), CIRCLE,
                          np.random.default_rng(0), 1.0)
    assert path.shape == (2, 2)


def test_rrt_star_needs_a_budget():
    with pytest.raises(ValueError, match="max_iterations and/or max_seconds"):
        RRTStar(max_iterations=None).solve(
            np.array([-50.0, 40.0]), np.array([50.0, 40.0]), CIRCLE, np.random.default_rng(0), 1.0
        )


# ---- magics-like options --------------------------------------------------------------------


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
    assert edges_clear(wall, a[:0], b[:0], 0.5, 4.0).shape == (0,)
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
