"""One timestep of the distributed planner: its configuration, the robots' horizon graphs,
the radio links between them, and the two ways of solving a timestep (the batched GBP
engine and the centralised joint LM graph)."""

from gbp_gtsam.scenarios.planning.batched import TeamEngine
from gbp_gtsam.scenarios.planning.config import PlannerConfig
from gbp_gtsam.scenarios.planning.horizon import HorizonModel, HorizonTerm
from gbp_gtsam.scenarios.planning.joint import joint_graph, means_from_values, solve_joint
from gbp_gtsam.scenarios.planning.links import Links, draw_radios, find_links
from gbp_gtsam.scenarios.planning.robots import Robot, horizon_timesteps
from gbp_gtsam.scenarios.planning.terms import InterRobotTerm, TrackingTerm, horizon_model

__all__ = [
    "Links",
    "PlannerConfig",
    "HorizonModel",
    "HorizonTerm",
    "InterRobotTerm",
    "Robot",
    "TeamEngine",
    "TrackingTerm",
    "draw_radios",
    "find_links",
    "horizon_model",
    "horizon_timesteps",
    "joint_graph",
    "means_from_values",
    "solve_joint",
]
