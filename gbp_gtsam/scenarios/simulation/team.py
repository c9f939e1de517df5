"""The bookkeeping every team simulator shares: robots alive and finished, the clock, the
guard and the recorded trajectory.

:class:`~gbp_gtsam.scenarios.simulation.simulator.Simulator` (GBP) and
:class:`~gbp_gtsam.scenarios.simulation.orca.OrcaSimulator` (the ORCA baseline) are
:class:`Team` s; the scenario runner (:class:`~gbp_gtsam.scenarios.runs.runner.ScenarioRunner`)
spawns robots into one, calls :meth:`Team.step` and reads what it recorded. (``Team`` was
called ``World``; "world" now means the map and its geometry only, the ``world`` stage.)
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any, TypeAlias

import numpy as np
import numpy.typing as npt

from gbp_gtsam.scenarios.simulation.guard import Guard
from gbp_gtsam.scenarios.simulation.recording import LinkSnapshot

#: One recorded timestep's horizons: time s, robot ids ``(N,)``, planned positions
#: ``(N, K, 2)`` m.
HorizonRecord: TypeAlias = tuple[float, npt.NDArray[np.int64], npt.NDArray[np.float64]]
#: One recorded timestep's links and radios: time s and the snapshot.
LinkRecord: TypeAlias = tuple[float, LinkSnapshot]


class Team:
    """A team of robots on a clock (subclasses implement ``spawn`` and :meth:`step`).

    Attributes:
        guard: flags robots whose state is not physical.
        robots: the robots alive (slot order); ``finished``: those that left on arrival.
        time: s; ``step_index``: timesteps taken.
        trajectory: per recorded robot state ``(t, rid, x, y, vx, vy)``.
        horizons, links: per recorded timestep the planned horizons and the radio links
            (GBP planners only; empty otherwise).
        gaps, gaps_velocity: with ``record_gap``, per timestep the largest |GBP − joint
            LM optimum| of any horizon position (m) and velocity (m/s) component.
    """

    def __init__(self, guard: Guard) -> None:
        self.guard = guard
        self.robots: list[Any] = []
        self.finished: list[Any] = []
        self.time = 0.0
        self.step_index = 0
        self.trajectory: list[tuple[float, int, float, float, float, float]] = []
        self.horizons: list[HorizonRecord] = []
        self.links: list[LinkRecord] = []
        self.gaps: list[float] = []
        self.gaps_velocity: list[float] = []

    def step(self) -> None:
        """Advance by one timestep and :meth:`record` it."""
        raise NotImplementedError

    def result_metrics(self) -> dict[str, Any]:
        """What this world adds to a finished run's metrics (``metrics.json``), before the
        summary line is made and the results are written once: nothing here; a runtime
        adds its ``runtime`` block, and ``outcome = "failed"`` with its ``error`` when it
        stopped the run."""
        return {}

    def record(self) -> None:
        """Append the robots' current states to :attr:`trajectory` (the runner records the
        initial state before the first step; every :meth:`step` records its end)."""
        t = round(self.time, 9)
        for r in self.robots:
            x, y, vx, vy = (float(v) for v in r.state)
            self.trajectory.append((t, r.rid, x, y, vx, vy))

    def run(self, steps: int, progress: Callable[[int, int], None] | None = None) -> None:
        """Run ``steps`` timesteps, or until every robot has arrived."""
        if not self.trajectory:
            self.record()
        for n in range(steps):
            self.step()
            if progress is not None:
                progress(n + 1, steps)
            if all(r.arrived for r in self.robots):
                break


def __getattr__(name: str) -> object:
    """``World``, the class's old name, until gbp_gtsam 0.3 (a DeprecationWarning)."""
    if name == "World":
        warnings.warn(
            "gbp_gtsam.scenarios.simulation.team.World is now Team (World means the map: "
            "the old name works until gbp_gtsam 0.3)",
            DeprecationWarning,
            stacklevel=2,
        )
        return Team
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
