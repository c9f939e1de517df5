"""The planners by name (``gbp_gtsam.scenarios.world.planners``: ``get_planner``, ``PLANNERS``)."""

from __future__ import annotations

import pytest

from gbp_gtsam.scenarios.world import (
    PLANNERS,
    GlobalPlanner,
    LanePlanner,
    RRTStar,
    StraightLine,
    get_planner,
)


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


def test_names_are_forgiving():
    assert get_planner("rrt_star", max_iterations=7) == RRTStar(max_iterations=7)
    assert get_planner("Rrt-Star") == RRTStar()
    assert set(PLANNERS) == {"rrtstar", "sp", "lanes", "straight"}
