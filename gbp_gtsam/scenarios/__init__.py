"""Multi-robot planning scenarios, in stages a run flows through: ``config`` (the scenario
and its parameters), ``world`` (maps, geometry, global planners), ``planning`` (one timestep
of the distributed planner), ``simulation`` (the robots over time), ``runs`` (one run: record,
report, results folder) and ``studies`` (experiments and sweeps).

The entry points are here: ``load_scenario``, ``Scenario``, ``run_scenario``,
``ScenarioRunner``, and for a planner of one's own ``PlannerConfig``, ``PlanningFactor`` and
``HorizonModel``.
"""

from gbp_gtsam.scenarios.config.factors import PlanningFactor
from gbp_gtsam.scenarios.config.scenario import Scenario, ScenarioError, load_scenario
from gbp_gtsam.scenarios.planning.config import PlannerConfig
from gbp_gtsam.scenarios.planning.horizon import HorizonModel, HorizonTerm
from gbp_gtsam.scenarios.planning.terms import horizon_model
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
from gbp_gtsam.scenarios.runs.runner import ScenarioRunner, run_scenario
from gbp_gtsam.scenarios.world import (
    Centerlines,
    GlobalPlanner,
    LaneGraph,
    LanePlanner,
    Map,
    NoPathFound,
    RRTStar,
    RRTStarResult,
    StraightLine,
    Tiles,
    get_planner,
    lane_graph,
)

__all__ = [
    "Centerlines",
    "GlobalPlanner",
    "HorizonModel",
    "HorizonTerm",
    "LaneGraph",
    "LanePlanner",
    "Map",
    "NoPathFound",
    "PlannerConfig",
    "PlanningFactor",
    "RRTStar",
    "RRTStarResult",
    "RunMetrics",
    "Scenario",
    "ScenarioError",
    "ScenarioRunner",
    "StraightLine",
    "Tiles",
    "compute_run_metrics",
    "distance_to_lines",
    "distance_to_path",
    "environment_collisions",
    "get_planner",
    "horizon_model",
    "inter_robot_collisions",
    "lane_graph",
    "load_scenario",
    "ppd_magics",
    "ppd_rmse",
    "ppd_sqrt_mean_segment",
    "run_scenario",
    "wall_crossings",
]
