"""The world the robots move in: map geometry (tiles, boxes, polygons, occupancy images), its
occupancy and distance field, exact colliders, corridor centre lines, and the global planners.

Modules: :mod:`~.geometry` (distance primitives), :mod:`~.exits` (exit cross-sections),
:mod:`~.tiles` (corridor tiles and their centre lines), :mod:`~.map` (:class:`Map`),
:mod:`~.raster` (images, occupancy, the thin-wall check), :mod:`~.parse` (reading a map from
plain data), :mod:`~.image` and :mod:`~.parse_image` (maps from image files),
:mod:`~.ros_map` (ROS ``map_server`` files), :mod:`~.planners` (global planners).
This package is also what the old path ``gbp_gtsam.scenarios.maps`` reads.
"""

# the old gbp_gtsam.scenarios.maps.Array (np.ndarray), kept importable from there
from gbp_gtsam.scenarios.world.exits import ExitLines
from gbp_gtsam.scenarios.world.geometry import Array as Array
from gbp_gtsam.scenarios.world.geometry import (
    box_depth,
    box_distance,
    point_segment_distance,
    points_in_polygon,
    polygon_distance,
    segment_box_distance,
    segment_segment_distance,
)
from gbp_gtsam.scenarios.world.image import ImageError, ImageObstacles
from gbp_gtsam.scenarios.world.map import Map
from gbp_gtsam.scenarios.world.planners import (
    PLANNERS,
    GlobalPlanner,
    LaneGraph,
    LanePlanner,
    NoPathFound,
    RRTStar,
    RRTStarResult,
    StraightLine,
    edges_clear,
    get_planner,
    lane_graph,
    offset_path,
    path_length,
    right_of,
    shortcut,
)
from gbp_gtsam.scenarios.world.raster import ThinWallError
from gbp_gtsam.scenarios.world.tiles import SIDE_VECTORS, TILE_OPENINGS, Centerlines, Tiles


def __getattr__(name: str) -> object:
    """``World`` (the old ``gbp_gtsam.scenarios.world.World``) moved to the simulation stage."""
    if name == "World":
        import importlib
        import warnings

        # (by name: the world stage sits below the simulation stage and imports nothing of it)
        team = importlib.import_module("gbp_gtsam.scenarios.simulation.team")
        warnings.warn(
            "gbp_gtsam.scenarios.world.World moved to gbp_gtsam.scenarios.simulation.team.Team "
            "(the old path works until gbp_gtsam 0.3)",
            DeprecationWarning,
            stacklevel=2,
        )
        return team.Team
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "PLANNERS",
    "SIDE_VECTORS",
    "TILE_OPENINGS",
    "Centerlines",
    "ExitLines",
    "GlobalPlanner",
    "ImageError",
    "ImageObstacles",
    "LaneGraph",
    "LanePlanner",
    "Map",
    "NoPathFound",
    "RRTStar",
    "RRTStarResult",
    "StraightLine",
    "ThinWallError",
    "Tiles",
    "box_depth",
    "box_distance",
    "edges_clear",
    "get_planner",
    "lane_graph",
    "offset_path",
    "path_length",
    "point_segment_distance",
    "points_in_polygon",
    "polygon_distance",
    "right_of",
    "segment_box_distance",
    "segment_segment_distance",
    "shortcut",
]
