"""Multi-robot planning scenarios: maps, global planners, the planner, metrics, runs."""

from gbp_gtsam.scenarios.runs.metrics import (
    RunMetrics,
    compute_run_metrics,
    distance_to_lines,
    distance_to_path,
    environment_collisions,
    inter_robot_collisions,
    ppd_magics,
    ppd_rmse,
    ppd_sqrt_mean_segment,
    wall_crossings,
)
from gbp_gtsam.scenarios.world import Centerlines, Map, Tiles
from gbp_gtsam.scenarios.world.planners import (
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

__all__ = [
    "Centerlines",
    "GlobalPlanner",
    "LaneGraph",
    "LanePlanner",
    "Map",
    "NoPathFound",
    "RRTStar",
    "RRTStarResult",
    "RunMetrics",
    "StraightLine",
    "Tiles",
    "compute_run_metrics",
    "distance_to_lines",
    "distance_to_path",
    "environment_collisions",
    "get_planner",
    "inter_robot_collisions",
    "lane_graph",
    "ppd_magics",
    "ppd_rmse",
    "ppd_sqrt_mean_segment",
    "wall_crossings",
]
