"""The world over time: robots on a clock, the GBP planner's timestep loop (spawn, links,
solve, motion, record), the guard that flags non-physical robots, and the ORCA baseline."""

from gbp_gtsam.scenarios.simulation.guard import Guard, RobotStateWarning, RunDivergedError
from gbp_gtsam.scenarios.simulation.simulator import Simulator
from gbp_gtsam.scenarios.simulation.solvers import SOLVERS, BatchedGBP, JointLM, TimestepSolver
from gbp_gtsam.scenarios.simulation.team import Team

__all__ = [
    "SOLVERS",
    "BatchedGBP",
    "Guard",
    "JointLM",
    "RobotStateWarning",
    "RunDivergedError",
    "Simulator",
    "Team",
    "TimestepSolver",
]


def __getattr__(name: str) -> object:
    """``World``, :class:`Team`'s old name (with a DeprecationWarning, until 0.3)."""
    if name == "World":
        from gbp_gtsam.scenarios.simulation import team

        return team.__getattr__("World")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
