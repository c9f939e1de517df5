"""Robots placed across their lane (``robots.lane_spread``), following their route's parallel
offset (``offset_path`` itself: tests/scenarios/world/planners/test_offset.py).

Closed forms: the 100 m junction's lanes run 4 m right of the corridor centre lines (x = 0,
y = 0); a robot placed ``o`` m right of its lane's centre follows lines ``4 + o`` m right of
the centre lines, its corners where two such lines meet.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gbp_gtsam.scenarios.config.scenario import ScenarioError, load_scenario
from gbp_gtsam.scenarios.runs import ScenarioRunner
from gbp_gtsam.scenarios.world import offset_path


def _right(d: np.ndarray) -> np.ndarray:
    return np.array([d[1], -d[0]])


def _lane_lines(path: np.ndarray) -> None:
    """Each segment of a junction route runs along a line parallel to an axis."""
    for p, q in itertools.pairwise(path):
        assert np.isclose(p[0], q[0]) or np.isclose(p[1], q[1])


def test_spread_robots_follow_their_lane_route_offset_by_their_place():
    spread = 5.0
    s = load_scenario("junction").replace(
        robots__count=200, robots__lane_spread=spread, duration=150.0
    )
    runner = ScenarioRunner(s)
    offsets = np.array([p.offset for p in runner.pending])
    assert np.all(np.abs(offsets) <= spread / 2)
    assert offsets.min() < -0.4 * spread and offsets.max() > 0.4 * spread  # the whole band
    assert len(np.unique(offsets)) == len(offsets)
    inbound, outbound = s.map.entries()
    out_dir = s.map.entry_directions()
    for p in runner.pending[:40]:
        a = int(np.flatnonzero((inbound == p.lane_start).all(axis=1))[0])
        b = int(np.flatnonzero((outbound == p.lane_goal).all(axis=1))[0])
        np.testing.assert_allclose(p.start, inbound[a] + p.offset * _right(-out_dir[a]))
        np.testing.assert_allclose(p.goal, outbound[b] + p.offset * _right(out_dir[b]))
        path = runner.route(p)
        centre = runner.planner.plan(p.lane_start, p.lane_goal, s.map, runner.rng, 1.0)
        np.testing.assert_array_equal(path[0], p.start)
        np.testing.assert_array_equal(path[-1], p.goal)
        np.testing.assert_allclose(path, offset_path(centre, p.offset), atol=1e-12)
        _lane_lines(path)
        # every segment stays within the lane band: 4 ± 2.5 m right of a centre line
        for u, v in itertools.pairwise(path):
            d = (v - u) / np.linalg.norm(v - u)
            line = abs(u @ _right(d))  # distance right of the centre line through 0
            assert 4 - spread / 2 - 1e-9 <= line <= 4 + spread / 2 + 1e-9
        assert s.map.segment_clear(path[:-1], path[1:], s.robots.radius).all()


def test_spread_is_seeded_and_off_by_default():
    s = load_scenario("junction").replace(robots__count=30, robots__lane_spread=4.0)
    a, b = ScenarioRunner(s), ScenarioRunner(s)
    assert [p.offset for p in a.pending] == [p.offset for p in b.pending]
    c = ScenarioRunner(s.replace(seed=1))
    assert [p.offset for p in a.pending] != [p.offset for p in c.pending]
    plain = ScenarioRunner(load_scenario("junction").replace(robots__count=30))
    assert all(p.offset == 0.0 and p.lane_start is None for p in plain.pending)
    inbound, _ = s.map.entries()
    assert all((inbound == p.start).all(axis=1).any() for p in plain.pending)


def test_spread_robots_run_and_spawn_at_their_place():
    s = load_scenario("junction").replace(
        robots__count=12, robots__lane_spread=5.0, duration=12.0
    )
    runner = ScenarioRunner(s)
    runner.run()
    assert len(runner.paths) == 12
    for rid, path in runner.paths.items():
        np.testing.assert_array_equal(path[0], runner.meta[rid]["start"])
        np.testing.assert_array_equal(path[-1], runner.meta[rid]["goal"])
    assert runner.sim.guard.flags == {}


def test_spread_with_the_straight_planner_plans_between_the_placed_points():
    s = load_scenario("junction").replace(
        robots__count=4, robots__lane_spread=3.0, planner="straight", mode="wt"
    )
    runner = ScenarioRunner(s)
    p = runner.pending[0]
    np.testing.assert_array_equal(runner.route(p), np.stack([p.start, p.goal]))


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"robots__lane_spread": 6.01}, r"lane_spread = 6.01 m: .*at most 2 · \(4 - 1\) = 6 m"),
        (
            {"robots__lane_spread": 4.0, "robots__radius": 3.5},
            r"radius 3.5 m would leave its lane .* at most 2 · \(4 - 3.5\) = 1 m",
        ),
        ({"robots__lane_spread": -1.0}, "lane_spread"),
    ],
)
def test_a_spread_wider_than_the_lane_is_refused(changes, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario("junction").replace(**changes)


def test_a_spread_without_lanes_is_refused():
    with pytest.raises(ScenarioError, match="only the 'junction' layout has lanes"):
        load_scenario("complex").replace(robots__lane_spread=1.0)
