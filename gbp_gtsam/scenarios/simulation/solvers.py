"""One timestep's solve of a team: :class:`TimestepSolver` and the in-process back ends.

A :class:`~gbp_gtsam.scenarios.simulation.simulator.Simulator` is the world (spawns, radios
and links, motion, the guard, the record); what it asks each timestep is "given the robots
and this timestep's links, where does every robot plan to be": the means ``(N, K, 4)`` of
their horizon variables (m, m/s). A :class:`TimestepSolver` answers it:

* :class:`BatchedGBP` (``run.solver = "gbp"``): distributed GBP, every robot's factors in the
  team's one batched engine (:class:`~gbp_gtsam.scenarios.planning.batched.TeamEngine`);
* :class:`JointLM` (``run.solver = "lm"``): the centralised reference, Levenberg–Marquardt on
  the joint graph of all robots (:mod:`~gbp_gtsam.scenarios.planning.joint`).

:data:`SOLVERS` lists them under the names ``run.solver`` accepts. The per-robot runtimes
are solvers too (:mod:`gbp_gtsam.runtime`: ``PerRobotGBP`` in memory, ``ZenohGBP`` over
Zenoh), each robot planning on its own.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, TypeAlias

import numpy as np
import numpy.typing as npt

from gbp_gtsam.scenarios.planning.joint import solve_joint
from gbp_gtsam.scenarios.planning.links import Links

if TYPE_CHECKING:
    from gbp_gtsam.scenarios.simulation.simulator import Simulator

#: The robots' horizon means ``(N, K, 4)`` (m, m/s).
Array: TypeAlias = npt.NDArray[np.float64]


class TimestepSolver(Protocol):
    """Solves one timestep of a team (module docstring)."""

    def solve(self, team: Simulator, links: Links) -> Array:
        """The robots' horizon means ``(N, K, 4)`` (robot slot order) for this timestep's
        ``links``; may raise :class:`~gbp_gtsam.solvers.engine.GBPDivergenceError`."""
        ...

    def result_metrics(self) -> dict[str, Any]:
        """What the solver adds to a finished run's metrics (e.g. a runtime's block)."""
        ...

    def close(self) -> None:
        """Release what the solver holds (worker processes, sessions)."""
        ...


class _InProcess:
    """A solver that holds nothing beyond the team: adds nothing to the metrics."""

    def result_metrics(self) -> dict[str, Any]:
        return {}

    def close(self) -> None:
        pass


@dataclass(frozen=True)
class BatchedGBP(_InProcess):
    """Distributed GBP on the team's batched engine (``team.team``, kept across timesteps)."""

    def solve(self, team: Simulator, links: Links) -> Array:
        return team.team.solve(team.robots, links)


@dataclass(frozen=True)
class JointLM(_InProcess):
    """The centralised reference in the loop: LM on the joint graph of every robot, from
    their current means."""

    def solve(self, team: Simulator, links: Links) -> Array:
        graph, values = team.joint_graph()
        return team.means_from_values(solve_joint(graph, values))


#: the timestep solvers by ``run.solver`` name
SOLVERS: dict[str, Callable[[], TimestepSolver]] = {"gbp": BatchedGBP, "lm": JointLM}
