"""The structured planner: the lane graph derived from a tile map, A* on it, lane routes.

Closed forms: the 100 m junction with a 16 m corridor has its border entries on the centre
lines 42 m from the centre and its lanes a quarter of the corridor width (4 m) off the centre
lines, on the right of the direction of travel.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from gbp_gtsam.scenarios.world import (
    LaneGraph,
    LanePlanner,
    Map,
    NoPathFound,
    lane_graph,
    path_length,
)

from .common import (
    CIRCLE,
    COMPLEX,
    JUNCTION,
    min_distance_between,
)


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


def test_lane_graph_refuses_open_worlds_and_bad_offsets():
    with pytest.raises(ValueError, match="no tiles"):
        LaneGraph.from_map(CIRCLE)
    with pytest.raises(ValueError, match="offset_fraction must be in"):
        LaneGraph.from_map(JUNCTION, offset_fraction=0.5)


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
    assert min_distance_between(we[1:-1], ew[1:-1]) == pytest.approx(2 * offset, abs=1e-6)
    assert min_distance_between(ns[1:-1], sn[1:-1]) == pytest.approx(2 * offset, abs=1e-6)
    # a right turn (west -> south) stays in the south-west quadrant
    ws = planner.plan(w, s, JUNCTION, rng, 1.0)
    assert np.all(ws[1:-1] < 0)


def test_routes_enter_on_the_inbound_lane_and_leave_on_the_outbound_lane():
    world = JUNCTION
    inbound, outbound = world.entries()
    centre_out = world.dead_ends() / 42.0  # unit vectors out of the map, per side
    planner = LanePlanner()
    rng = np.random.default_rng(0)
    for a, b in itertools.permutations(range(4), 2):
        path = planner.plan(inbound[a], outbound[b], world, rng, 1.0)
        np.testing.assert_array_equal(path[0], inbound[a])
        np.testing.assert_array_equal(path[-1], outbound[b])
        first = (path[1] - path[0]) / np.linalg.norm(path[1] - path[0])
        last = (path[-1] - path[-2]) / np.linalg.norm(path[-1] - path[-2])
        np.testing.assert_allclose(first, -centre_out[a], atol=1e-12)  # straight in
        np.testing.assert_allclose(last, centre_out[b], atol=1e-12)  # straight out
        assert world.segment_clear(path[:-1], path[1:], 1.0).all()
        # every segment keeps to the right of its direction of travel: the lane is 4 m to
        # the right of the corridor centre line it runs along
        for p, q in itertools.pairwise(path):
            d = (q - p) / np.linalg.norm(q - p)
            right = np.array([d[1], -d[0]])
            mid = (p + q) / 2
            along_x = abs(d[0]) > 0.5  # an east-west corridor: centre line y = 0
            offset = mid[1] if along_x else mid[0]
            assert offset * (right[1] if along_x else right[0]) == pytest.approx(4.0)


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
    # the graph the planner uses lacks the blocked lanes of the derived one
    full, cut = LaneGraph.from_map(blocked), LanePlanner().graph(blocked, 1.0)
    assert len(cut.edges) < len(full.edges) == len(lane_graph(JUNCTION).edges)


def test_lanes_need_tiles():
    with pytest.raises(ValueError, match="no tiles"):
        LanePlanner().plan(np.zeros(2), np.ones(2), CIRCLE, np.random.default_rng(0), 1.0)
