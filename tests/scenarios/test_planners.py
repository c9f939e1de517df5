"""Global planners: RRT*, lane graph + A*, straight line, registry."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from gbp_gtsam.scenarios.world import Map
from gbp_gtsam.scenarios.world.planners import (
    GlobalPlanner,
    LaneGraph,
    LanePlanner,
    NoPathFound,
    RRTStar,
    StraightLine,
    get_planner,
    lane_graph,
    path_length,
)

COMPLEX = Map.complex()
JUNCTION = Map.junction()
CIRCLE = Map.open(
    (-60, 60, -60, 60),
    polygons=[
        [(-5, -5), (5, -5), (5, 5), (-5, 5)],
        [(20, 10), (30, 15), (22, 25)],
        [(-25, 15), (-15, 20), (-20, 30), (-30, 25)],
    ],
)


def _dense(path: np.ndarray, spacing: float = 0.05) -> np.ndarray:
    pts = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / spacing)) + 1)
        pts.append(a + np.linspace(0, 1, n)[1:, None] * (b - a))
    return np.concatenate(pts)


def _min_distance_between(p: np.ndarray, q: np.ndarray) -> float:
    a, b = _dense(p, 0.1), _dense(q, 0.1)
    return float(np.min(np.linalg.norm(a[:, None] - b[None], axis=2)))


# ---- RRT* -----------------------------------------------------------------------------------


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
    assert np.all(COMPLEX.clearance(_dense(path)) >= 2.0 - 1e-9)
    assert np.all(COMPLEX.clearance(_dense(res.raw_path)) >= 2.0 - 1e-9)


def test_rrt_star_smoothing_never_lengthens(complex_run):
    _, _, res = complex_run
    assert res.cost <= res.raw_cost + 1e-9
    assert res.cost == pytest.approx(path_length(res.path))
    assert len(res.path) <= len(res.raw_path)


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
    assert np.all(CIRCLE.clearance(_dense(p1)) >= 2.0 - 1e-9)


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
    with pytest.raises(NoPathFound, match="no free space"):
        RRTStar(max_iterations=50).plan(
            np.array([-5.0, 0.0]), np.array([5.0, 0.0]), world, np.random.default_rng(0), 1.0
        )
    narrow = Map.junction(tile_size=20.0, corridor_width=0.2)  # 4 m corridors
    with pytest.raises(NoPathFound, match="start clearance"):
        RRTStar(max_iterations=50).plan(
            np.array([-8.0, 0.0]), np.array([0.0, 8.0]), narrow, np.random.default_rng(0), 2.5
        )


def test_rrt_star_straight_when_visible():
    path = RRTStar().plan(np.array([-50.0, 40.0]), np.array([50.0, 40.0]), CIRCLE,
                          np.random.default_rng(0), 1.0)
    assert path.shape == (2, 2)


# ---- lanes ----------------------------------------------------------------------------------


def test_lane_graph_is_derived_two_lanes_per_corridor_piece():
    for world in (JUNCTION, COMPLEX):
        g = LaneGraph.from_map(world)
        cl = world.centerlines()
        assert (~g.terminal).sum() == 2 * len(cl.edges)
        assert g.terminal.sum() == len(world.dead_ends())
        for geo, (a, b) in zip(g.geometry, g.edges, strict=True):
            np.testing.assert_allclose(geo[0], g.nodes[a])
            np.testing.assert_allclose(geo[-1], g.nodes[b])
        # every lane edge keeps a quarter of the corridor width from the walls
        w = world.tiles.width_m
        segs_a = np.concatenate([geo[:-1] for geo in g.geometry])
        segs_b = np.concatenate([geo[1:] for geo in g.geometry])
        assert np.all(world.segment_distance(segs_a, segs_b) >= w / 4 - 1e-9)


def test_junction_routes_drive_on_the_right_and_opposite_lanes_are_disjoint():
    n, e, s, w = JUNCTION.dead_ends()  # N, E, S, W entries
    planner = LanePlanner()
    rng = np.random.default_rng(0)
    we = planner.plan(w, e, JUNCTION, rng, 1.0)
    ew = planner.plan(e, w, JUNCTION, rng, 1.0)
    ns = planner.plan(n, s, JUNCTION, rng, 1.0)
    sn = planner.plan(s, n, JUNCTION, rng, 1.0)
    np.testing.assert_array_equal(we[0], w)
    np.testing.assert_array_equal(we[-1], e)
    assert np.all(we[1:-1, 1] < 0)  # eastbound: south side
    assert np.all(ew[1:-1, 1] > 0)  # westbound: north side
    assert np.all(ns[1:-1, 0] < 0)  # southbound: west side
    assert np.all(sn[1:-1, 0] > 0)  # northbound: east side
    offset = 0.25 * 16.0
    assert _min_distance_between(we[1:-1], ew[1:-1]) == pytest.approx(2 * offset, abs=1e-6)
    assert _min_distance_between(ns[1:-1], sn[1:-1]) == pytest.approx(2 * offset, abs=1e-6)
    # a right turn (west -> south) stays in the south-west quadrant
    ws = planner.plan(w, s, JUNCTION, rng, 1.0)
    assert np.all(ws[1:-1] < 0)


def test_complex_every_dead_end_reaches_every_other():
    planner = LanePlanner()
    rng = np.random.default_rng(0)
    ends = COMPLEX.dead_ends()
    for a, b in itertools.permutations(range(len(ends)), 2):
        path = planner.plan(ends[a], ends[b], COMPLEX, rng, 2.0)
        np.testing.assert_array_equal(path[0], ends[a])
        np.testing.assert_array_equal(path[-1], ends[b])
        assert COMPLEX.segment_clear(path[:-1], path[1:], 2.0).all()


def test_astar_equals_dijkstra():
    g = lane_graph(COMPLEX)
    dist = dijkstra(g.csgraph(), directed=True, indices=g.terminals)
    for i, a in enumerate(g.terminals):
        for b in g.terminals:
            if a == b:
                continue
            nodes, cost = g.astar(int(a), int(b))
            assert cost == pytest.approx(dist[i, b], rel=1e-12)
            assert nodes[0] == a and nodes[-1] == b
            # the polyline between terminals has exactly the route's length
            path, length = g.route(g.nodes[a], g.nodes[b])
            assert length == pytest.approx(cost)
            assert path_length(path) == pytest.approx(cost)


def test_route_from_mid_corridor_joins_a_lane():
    g = lane_graph(JUNCTION)
    path, _ = g.route(np.array([-30.0, 0.0]), np.array([30.0, 0.0]))
    assert np.all(path[1:-1, 1] == pytest.approx(-4.0))  # joins the eastbound lane
    path, _ = g.route(np.array([30.0, 0.0]), np.array([-30.0, 0.0]))
    assert np.all(path[1:-1, 1] == pytest.approx(4.0))


def test_lanes_blocked_by_an_obstacle_are_dropped():
    blocked = Map.from_tiles(["┼"], 100.0, 0.16, boxes=[(20, 30, -8, 8)], name="blocked")
    n, e, s, w = blocked.dead_ends()
    rng = np.random.default_rng(0)
    with pytest.raises(NoPathFound):
        LanePlanner().plan(w, e, blocked, rng, 1.0)
    path = LanePlanner().plan(w, n, blocked, rng, 1.0)
    assert blocked.segment_clear(path[:-1], path[1:], 1.0).all()


def test_lanes_need_tiles():
    with pytest.raises(ValueError, match="no tiles"):
        LanePlanner().plan(np.zeros(2), np.ones(2), CIRCLE, np.random.default_rng(0), 1.0)


# ---- straight and registry ------------------------------------------------------------------


def test_straight_line():
    path = StraightLine().plan(np.array([1.0, 2.0]), np.array([3.0, 4.0]), CIRCLE, None, 1.0)
    np.testing.assert_array_equal(path, [[1, 2], [3, 4]])


def test_registry():
    assert isinstance(get_planner("rrtstar"), RRTStar)
    assert isinstance(get_planner("RRT*", max_iterations=10), RRTStar)
    assert isinstance(get_planner("sp"), LanePlanner)
    assert isinstance(get_planner("lanes"), LanePlanner)
    assert isinstance(get_planner("straight"), StraightLine)
    for name in ("rrtstar", "sp", "straight"):
        assert isinstance(get_planner(name), GlobalPlanner)
    with pytest.raises(ValueError, match="unknown planner 'dijkstra'"):
        get_planner("dijkstra")
    with pytest.raises(ValueError, match="bad options"):
        get_planner("rrtstar", colour=1)
