"""The world over time: robots on a clock, the GBP planner's timestep loop (spawn, links,
solve, motion, record), the guard that flags non-physical robots, and the ORCA baseline."""

from gbp_gtsam.scenarios.simulation.guard import Guard, RobotStateWarning, RunDivergedError
from gbp_gtsam.scenarios.simulation.simulator import Simulator
from gbp_gtsam.scenarios.simulation.solvers import SOLVERS, BatchedGBP, JointLM, TimestepSolver
from gbp_gtsam.scenarios.simulation.team import World

__all__ = [
    "SOLVERS",
    "BatchedGBP",
    "Guard",
    "JointLM",
    "RobotStateWarning",
    "RunDivergedError",
    "Simulator",
    "TimestepSolver",
    "World",
]
