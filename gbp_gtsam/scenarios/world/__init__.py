"""The world the robots move in: map geometry (tiles, boxes, polygons), its occupancy and
distance field, exact colliders, corridor centre lines, and the global planners."""

from gbp_gtsam.scenarios.world.maps import Centerlines, Map, ThinWallError, Tiles
from gbp_gtsam.scenarios.world.planners import (
    PLANNERS,
    GlobalPlanner,
    LaneGraph,
    LanePlanner,
    NoPathFound,
    RRTStar,
    RRTStarResult,
    StraightLine,
    get_planner,
    lane_graph,
)


def __getattr__(name: str) -> object:
    """``World`` (the old ``gbp_gtsam.scenarios.world.World``) moved to the simulation stage."""
    if name == "World":
        import warnings

        from gbp_gtsam.scenarios.simulation import team

        warnings.warn(
            "gbp_gtsam.scenarios.world.World moved to gbp_gtsam.scenarios.simulation.team "
            "(the old path works until gbp_gtsam 0.3)",
            DeprecationWarning,
            stacklevel=2,
        )
        return team.World
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "PLANNERS",
    "Centerlines",
    "GlobalPlanner",
    "LaneGraph",
    "LanePlanner",
    "Map",
    "NoPathFound",
    "RRTStar",
    "RRTStarResult",
    "StraightLine",
    "ThinWallError",
    "Tiles",
    "get_planner",
    "lane_graph",
]
