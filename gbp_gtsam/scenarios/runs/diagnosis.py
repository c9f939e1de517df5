"""Why a run went the way it did, per robot: its status, the stall warnings and the reason it
did not arrive.

:func:`robot_status` reads the simulator and the spawn log of a run (arrived and when, the
largest speed, the guard's flags); :func:`stall_warnings` finds, from the run's record alone,
what went wrong without the guard noticing (deadlocks, robots driven backwards);
:func:`not_arrived_reasons` names, for every robot that did not arrive, the first of
:data:`REASONS` that applies and how far it still had to go. Whether a robot arrived is the
simulator's (``robots.arrive_rule``): a junction robot that crossed its exit's line has
arrived however far from its exit point it crossed, so it is never ``stuck_near_goal``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, Protocol

import numpy as np

from gbp_gtsam.scenarios.config.scenario import Scenario
from gbp_gtsam.scenarios.planning.config import PlannerConfig
from gbp_gtsam.scenarios.runs.record import RunRecord
from gbp_gtsam.scenarios.runs.spawning import SpawnLog
from gbp_gtsam.scenarios.world import point_segment_distance

Array = np.ndarray


class RunState(Protocol):
    """What the diagnosis, the flow and the report read of a (finished or running) run: its
    scenario, simulator, spawn log, configuration and how it ended (a
    :class:`~gbp_gtsam.scenarios.runs.runner.ScenarioRunner` is one)."""

    @property
    def scenario(self) -> Scenario: ...

    @property
    def sim(self) -> Any: ...

    @property
    def spawns(self) -> SpawnLog: ...

    @property
    def config(self) -> Any: ...

    @property
    def outcome(self) -> str: ...

    @property
    def error(self) -> str | None: ...


@dataclass
class RobotStatus:
    """How one robot's run went (``metrics.json``'s ``robot_status`` entries).

    Attributes:
        robot: its column in the run's record (robots in id order).
        rid: its id in the simulator.
        arrived: whether it reached its goal; ``arrival_time``: when (s; None if not).
        max_speed: its largest speed (m/s; None if never measured).
        flags: the guard's flags, plus ``"not_arrived"``.
        warnings: what it did wrong without the guard noticing (:func:`stall_warnings`).
        reason: why it did not arrive, one of :data:`REASONS` (None if it arrived).
        remaining_m: the distance it still had to go to its goal (m; None if it arrived):
            its global path's length left, or the straight line to the goal where that is
            longer (:func:`not_arrived_reasons`); ``remaining_s``: the time that takes at
            ``v_target`` (s).
    """

    robot: int
    rid: int
    arrived: bool
    arrival_time: float | None
    max_speed: float | None
    flags: list[str]
    warnings: list[str] = field(default_factory=list)
    reason: str | None = None
    remaining_m: float | None = None
    remaining_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The ``metrics.json`` entry (these keys, in this order)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> RobotStatus:
        """The status a ``metrics.json`` entry holds (keys it lacks get their defaults)."""
        known = {f.name for f in fields(cls)}
        kw = {k: v for k, v in d.items() if k in known}
        kw.setdefault("robot", -1)
        kw.setdefault("rid", kw["robot"])
        kw.setdefault("arrived", False)
        kw.setdefault("arrival_time", None)
        kw.setdefault("max_speed", None)
        kw.setdefault("flags", [])
        return cls(**kw)


def robot_status(runner: RunState) -> list[RobotStatus]:
    """Per robot (in id order, the order of ``RunRecord``'s columns): whether and when it
    arrived (s; None if it did not), its largest speed (m/s) and the guard's flags (plus
    ``"not_arrived"``). :func:`diagnose` adds the ``warnings`` (:func:`stall_warnings`) and
    ``reason``, ``remaining_m``, ``remaining_s`` (:func:`not_arrived_reasons`)."""
    sim = runner.sim
    robots = {r.rid: r for r in (*sim.finished, *sim.robots)}
    out = []
    for j, rid in enumerate(sorted(runner.spawns.spawned)):
        r = robots.get(rid)
        flags = list(sim.guard.flags.get(rid, []))
        arrived = bool(r is not None and r.arrived)
        if not arrived:
            flags.append("not_arrived")
        out.append(
            RobotStatus(
                robot=j,
                rid=rid,
                arrived=arrived,
                arrival_time=r.arrived_at if arrived and r is not None else None,
                max_speed=sim.guard.max_speed.get(rid),
                flags=flags,
            )
        )
    return out


def diagnose(status: list[RobotStatus], rec: RunRecord, config: PlannerConfig) -> None:
    """Fill in every robot's ``warnings`` (:func:`stall_warnings`) and, for those that did
    not arrive, ``reason``, ``remaining_m`` and ``remaining_s`` (:func:`not_arrived_reasons`)."""
    warned = stall_warnings(rec, [x.arrived for x in status], config)
    for x, w in zip(status, warned, strict=True):
        x.warnings = w
    for x, why in zip(status, not_arrived_reasons(rec, status, config), strict=True):
        x.reason, x.remaining_m, x.remaining_s = (
            why["reason"], why["remaining_m"], why["remaining_s"]
        )


#: why a spawned robot did not arrive, in the order the first that applies is chosen
#: (:func:`not_arrived_reasons`); ``metrics["reasons"]`` also counts the robots that never
#: spawned: ``queued`` (due, waiting for a free start) and ``not_due`` (due after the end)
REASONS = (
    "non_finite",
    "diverged",
    "off_map",
    "deadlocked",
    "driven_backwards",
    "stuck_near_goal",
    "stalled",
    "en_route",
)


def not_arrived_reasons(
    rec: RunRecord,
    status: Sequence[RobotStatus],
    config: PlannerConfig,
    window: float = 10.0,
) -> list[dict[str, Any]]:
    """Per robot (``status`` as :func:`robot_status` gives it, with its ``warnings`` from
    :func:`stall_warnings`): ``reason`` why it did not arrive (None if it did),
    ``remaining_m``, the distance it still had to go to its goal (m; None if it arrived):
    the length of its global path from the point closest to its last position on to the
    goal, or the straight line from its last position to the goal where that is longer
    (a robot past the path's end, or pushed off it), so never 0 for a robot that did not
    arrive; and ``remaining_s``, the time it would need for that at ``v_target`` (s).

    The reason is the first of :data:`REASONS` that applies:

    * ``non_finite``, ``diverged``, ``off_map``: the guard's flags (its state is not
      physical, so nothing else about it is meaningful);
    * ``deadlocked``, ``driven_backwards``: the stall warnings;
    * ``stuck_near_goal``: at the end within ``near = tolerance + 2 · safety_multiplier ·
      radius`` of its goal (e.g. another robot parked on it) and it gained less than
      ``0.05 · v_target · window`` on its goal over the last ``window`` s;
    * ``stalled``: the same lack of progress farther from its goal (e.g. in a jam);
    * ``en_route``: still gaining on its goal at the end, or present for less than
      ``window`` s (the run ended before it could arrive).
    """
    times, pos = np.asarray(rec.times, float), rec.positions
    out: list[dict[str, Any]] = []
    for i, x in enumerate(status):
        if x.arrived:
            out.append({"reason": None, "remaining_m": None, "remaining_s": None})
            continue
        present = np.flatnonzero(~np.isnan(pos[:, i, 0])) if len(times) else np.zeros(0, int)
        last = pos[present[-1], i] if len(present) else None
        goal = np.asarray(rec.goals[i], float)
        remaining = None
        if last is not None and np.all(np.isfinite(last)):
            path = np.asarray(rec.paths[i], float).reshape(-1, 2)
            length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
            s = float(_along(last[None], path)[0]) if len(path) >= 2 else length
            along = max(0.0, length - min(max(s, 0.0), length))
            remaining = max(along, float(np.linalg.norm(goal - last)))
        flags, warnings = set(x.flags), set(x.warnings)
        reason = next((f for f in REASONS[:5] if f in flags | warnings), None)
        if reason is None and remaining is not None and last is not None:
            t_last = times[present[-1]]
            k0 = present[np.searchsorted(times[present], t_last - window - 1e-9)]
            left = float(np.linalg.norm(goal - last))
            if t_last - times[present[0]] < window - 1e-9:
                reason = "en_route"
            elif np.linalg.norm(goal - pos[k0, i]) - left >= 0.05 * config.robots.v_target * window:
                reason = "en_route"
            elif left <= (
                config.tolerance + 2 * config.planning.safety_multiplier * float(rec.radii[i])
            ):
                reason = "stuck_near_goal"
            else:
                reason = "stalled"
        out.append(
            {
                "reason": reason or "en_route",
                "remaining_m": remaining,
                "remaining_s": None if remaining is None else remaining / config.robots.v_target,
            }
        )
    return out


def _along(points: Array, path: Array) -> Array:
    """Signed arc length (m) along polyline ``path`` ``(m, 2)`` of the closest point to each
    of ``points`` ``(n, 2)``: ``(n,)``; before the start (or past the end) it extends the
    first (last) segment, so moving backwards from the start is negative."""
    a, b = path[:-1], path[1:]
    seg = b - a
    ln = np.linalg.norm(seg, axis=1)
    keep = ln > 0
    a, seg, ln = a[keep], seg[keep], ln[keep]
    if not len(a):
        return np.zeros(len(points))
    cum = np.concatenate([[0.0], np.cumsum(ln)[:-1]])
    out = np.empty(len(points))
    for i in range(0, len(points), 2048):
        p = points[i : i + 2048]
        k = point_segment_distance(p, a, a + seg).argmin(axis=1)
        t = np.einsum("ij,ij->i", p - a[k], seg[k]) / ln[k]
        lo = np.where(k == 0, -np.inf, 0.0)
        hi = np.where(k == len(a) - 1, np.inf, ln[k])
        out[i : i + 2048] = cum[k] + np.clip(t, lo, hi)
    return out


def stall_warnings(
    rec: RunRecord, arrived: list[bool], config: PlannerConfig, window: float = 10.0
) -> list[list[str]]:
    """Per robot, what the run did wrong without the guard noticing (from the record only):

    * ``"deadlocked"``: at the end of the run, two robots that have not arrived, each in
      front of the other (the other is on its side of the goal) within
      ``3 · safety_multiplier · (r_a + r_b) / 2`` of each other, and neither gained more
      than ``0.05 · v_target · window`` metres on its goal over the last ``window`` s
      (e.g. two robots exactly head-on: symmetric, no side to pass on);
    * ``"driven_backwards"`` (``wt``/``pt`` mode): the robot moved more than two radii back
      along its global path (signed arc length below its running maximum) while no other
      robot was within that distance (so not pushed aside by traffic; e.g. a straight path
      through a wall in PT, the obstacle pushing the robot back).
    """
    times, pos = np.asarray(rec.times, float), rec.positions
    T, N = pos.shape[:2]
    out: list[list[str]] = [[] for _ in range(N)]
    if T < 2 or N == 0:
        return out
    radii = np.asarray(rec.radii, float)
    goals = np.asarray(rec.goals, float)
    if times[-1] - times[0] >= window - 1e-9:
        k0 = int(np.searchsorted(times, times[-1] - window - 1e-9))
        first, last = pos[k0], pos[-1]
        stuck = [
            i
            for i in range(N)
            if not arrived[i]
            and not np.isnan(first[i, 0])
            and not np.isnan(last[i, 0])
            and np.linalg.norm(goals[i] - first[i]) - np.linalg.norm(goals[i] - last[i])
            < 0.05 * config.robots.v_target * window
        ]
        for x, i in enumerate(stuck):
            for j in stuck[x + 1 :]:
                d = last[j] - last[i]
                reach = 1.5 * config.planning.safety_multiplier * (radii[i] + radii[j])
                near = np.linalg.norm(d) < reach
                facing = d @ (goals[i] - last[i]) > 0 and -d @ (goals[j] - last[j]) > 0
                if near and facing:
                    for k in (i, j):
                        if "deadlocked" not in out[k]:
                            out[k].append("deadlocked")
    if config.run.mode == "local":
        return out
    for i in range(N):
        path = np.asarray(rec.paths[i], float).reshape(-1, 2)
        present = np.flatnonzero(~np.isnan(pos[:, i, 0]))
        if len(path) < 2 or len(present) < 2:
            continue
        s = _along(pos[present, i], path)
        back = np.flatnonzero(np.maximum.accumulate(s) - s > 2 * radii[i])
        for t in present[back]:
            others = np.delete(pos[t], i, axis=0)
            gap = np.linalg.norm(others - pos[t, i], axis=1)
            if not np.any(gap < 3 * config.planning.safety_multiplier * radii[i]):
                out[i].append("driven_backwards")
                break
    return out
