"""Global planners behind one interface: ``plan(start, goal, world, rng, clearance) -> (n, 2)``.

* ``"rrtstar"``: :class:`RRTStar`, sampling-based, asymptotically optimal.
* ``"sp"`` / ``"lanes"``: :class:`LanePlanner`, A* on the map's directed lane graph.
* ``"straight"``: :class:`StraightLine`, ``[start, goal]``.
"""

from __future__ import annotations

from typing import Any

from gbp_gtsam.scenarios.world.planners.base import GlobalPlanner, NoPathFound
from gbp_gtsam.scenarios.world.planners.lanes import LaneGraph, LanePlanner, lane_graph
from gbp_gtsam.scenarios.world.planners.offset import offset_path, right_of
from gbp_gtsam.scenarios.world.planners.rrt_star import (
    RRTStar,
    RRTStarResult,
    edges_clear,
    path_length,
    shortcut,
)
from gbp_gtsam.scenarios.world.planners.straight import StraightLine

PLANNERS: dict[str, type] = {
    "rrtstar": RRTStar,
    "sp": LanePlanner,
    "lanes": LanePlanner,
    "straight": StraightLine,
}


def get_planner(name: str, **options: Any) -> GlobalPlanner:
    """A planner by name (case-insensitive; ``"rrt*"`` and ``"rrt_star"`` also accepted).

    Args:
        name: one of :data:`PLANNERS`.
        **options: fields of the planner's config dataclass (e.g. ``max_iterations``).

    Raises:
        ValueError: for an unknown name or option.
    """
    key = name.lower().replace("*", "star").replace("_", "").replace("-", "")
    if key not in PLANNERS:
        raise ValueError(f"unknown planner {name!r}; expected one of {', '.join(PLANNERS)}")
    try:
        planner: GlobalPlanner = PLANNERS[key](**options)
    except TypeError as e:
        raise ValueError(f"planner {name!r}: bad options {options!r}: {e}") from None
    return planner


__all__ = [
    "PLANNERS",
    "GlobalPlanner",
    "LaneGraph",
    "LanePlanner",
    "NoPathFound",
    "RRTStar",
    "RRTStarResult",
    "StraightLine",
    "edges_clear",
    "get_planner",
    "lane_graph",
    "offset_path",
    "path_length",
    "right_of",
    "shortcut",
]
