"""The physical-state guard: robots whose state is not physical are reported, never hidden.

After every timestep the simulator hands the guard each robot's state ``[x, y, vx, vy]``
(m, m/s) and horizon means. A robot is *flagged* (once per flag, with the time and the
value that tripped it) when

* ``"diverged"``: its speed exceeds ``speed_factor`` times its target speed. The planner
  keeps the horizon state within ``horizon_leash · v · T`` of the robot, so a plan asks
  for about ``v`` on average; in the paper's scenarios robots measured at most ~1.9 v
  (dense RRT* runs in the complex map, :mod:`tests.scenarios.test_guard`), so the
  default 3 v leaves room for avoidance manoeuvres and flags what no plan should do;
* ``"off_map"``: its position is more than ``margin`` metres outside the map's bounds;
* ``"non_finite"``: its state or a horizon mean is NaN or infinite.

Nothing is clamped: a flagged robot keeps moving as its plan says, and the run's
results say which robots were flagged, when and why (``metrics.json``: ``robot_status``,
``robots_flagged``, ``flags``). A :class:`RobotStateWarning` is issued at the first flag
of each robot.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TypeAlias

import numpy as np
import numpy.typing as npt

#: States ``(N, 4)`` and horizon means ``(N, K, 4)``.
Array: TypeAlias = npt.NDArray[np.float64]
#: Robot ids ``(N,)``.
IntArray: TypeAlias = npt.NDArray[np.int64]

#: Every flag the guard raises.
FLAGS = ("diverged", "off_map", "non_finite")


class RobotStateWarning(UserWarning):
    """A robot's state is not physical (see :mod:`gbp_gtsam.scenarios.simulation.guard`)."""


class RunDivergedError(FloatingPointError):
    """GBP's means went non-finite during a timestep: the run cannot go on.

    ``rids``: the robots whose variables diverged; ``time``: simulated seconds. The
    robots are flagged ``"non_finite"`` before this is raised; what was simulated up to
    the failing timestep is kept (:class:`~gbp_gtsam.scenarios.runs.runner.ScenarioRunner`
    stops there and reports the run as diverged).
    """

    def __init__(self, message: str, rids: tuple[int, ...] = (), time: float = math.nan):
        super().__init__(message)
        self.rids = rids
        self.time = time


@dataclass(frozen=True)
class GuardEvent:
    """One flag raised: at ``time`` s, robot ``rid``, ``flag``, and the offending ``value``
    (speed m/s, distance outside the map m, or NaN)."""

    time: float
    rid: int
    flag: str
    value: float


@dataclass
class Guard:
    """Watches robots' states; see the module docstring.

    Args:
        speed_factor: a speed above ``speed_factor · v_target`` is ``"diverged"``.
        bounds: ``(xmin, xmax, ymin, ymax)`` m of the map, or None (no off-map test).
        margin: how far outside ``bounds`` (m) is ``"off_map"``.
        warn: issue a :class:`RobotStateWarning` at each robot's first flag.
    """

    speed_factor: float = 3.0
    bounds: tuple[float, float, float, float] | None = None
    margin: float = 10.0
    warn: bool = True
    events: list[GuardEvent] = field(default_factory=list)
    flags: dict[int, list[str]] = field(default_factory=dict)
    max_speed: dict[int, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed_factor) and self.speed_factor > 0):
            raise ValueError(f"guard speed_factor must be > 0, got {self.speed_factor}")
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise ValueError(f"guard margin must be >= 0, got {self.margin}")

    def check(
        self,
        time: float,
        rids: Sequence[int] | IntArray,
        states: Array,
        means: Array,
        v_target: float,
    ) -> list[GuardEvent]:
        """Check robots ``rids`` ``(N,)`` with ``states`` ``(N, 4)`` and horizon ``means``
        ``(N, K, 4)`` at ``time`` s; returns the new :class:`GuardEvent` s."""
        ids = np.asarray(rids, dtype=np.int64)
        if ids.size == 0:
            return []
        states = np.asarray(states, dtype=float)
        speed = np.hypot(states[:, 2], states[:, 3])
        finite = np.isfinite(states).all(axis=1) & np.isfinite(means).all(axis=(1, 2))
        new: list[GuardEvent] = []
        for i in np.flatnonzero(finite):
            rid = int(ids[i])
            if speed[i] > self.max_speed.get(rid, -1.0):
                self.max_speed[rid] = float(speed[i])
        tests = [("non_finite", ~finite, np.full(ids.size, math.nan))]
        tests.append(("diverged", finite & (speed > self.speed_factor * v_target), speed))
        if self.bounds is not None:
            xmin, xmax, ymin, ymax = self.bounds
            x, y = states[:, 0], states[:, 1]
            out = np.maximum.reduce([xmin - x, x - xmax, ymin - y, y - ymax, np.zeros_like(x)])
            tests.append(("off_map", finite & (out > self.margin), out))
        for flag, hit, value in tests:
            for i in np.flatnonzero(hit):
                rid = int(ids[i])
                have = self.flags.setdefault(rid, [])
                if flag in have:
                    continue
                have.append(flag)
                ev = GuardEvent(round(float(time), 9), rid, flag, float(value[i]))
                new.append(ev)
                if self.warn and len(have) == 1:
                    warnings.warn(_describe(ev, v_target, self), RobotStateWarning, stacklevel=3)
        self.events.extend(new)
        return new

    @property
    def flagged(self) -> list[int]:
        """Robot ids with at least one flag, sorted."""
        return sorted(self.flags)


def _describe(ev: GuardEvent, v_target: float, guard: Guard) -> str:
    if ev.flag == "diverged":
        why = (
            f"speed {ev.value:.3g} m/s > {guard.speed_factor:g} x its target speed "
            f"{v_target:g} m/s"
        )
    elif ev.flag == "off_map":
        why = f"{ev.value:.3g} m outside the map (more than {guard.margin:g} m)"
    else:
        why = "its state or plan is not finite"
    return f"robot {ev.rid} at t = {ev.time:g} s: {why} (flagged {ev.flag!r})"
