"""When and where a run's robots enter: the spawn schedule, the spawn queue and its log.

A scenario's robots are *scheduled* once, before the run (:func:`spawn_schedule`): each gets
its start, goal and the time it is *due* (all at t = 0, or robot ``i`` at ``i / spawn_rate``
s). At every timestep a *spawn pass* (:func:`spawn_pass`) spawns the robots that are due and
whose start is free; the others wait in the queue. What happened is kept in a
:class:`SpawnLog`: the robots still pending, those spawned (when, where, on which global
path) and the queue's length after every pass. The flow (:mod:`.flow`) and the run's record
(:mod:`.record`) read the log, not the runner.

In this module "schedule" means only this: when each robot is due.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gbp_gtsam.scenarios.config.scenario import Scenario
from gbp_gtsam.scenarios.world import right_of

Array = np.ndarray

#: the clearance (m) a start must have around a spawning robot's bounding circle
SPAWN_CLEARANCE = 0.5


@dataclass
class PendingSpawn:
    """A robot of the scenario not spawned yet: where, when, and its place across its lane."""

    start: Array  # m, where the robot spawns (its lane place, when spread)
    goal: Array  # m
    due: float  # s
    offset: float = 0.0  # m, right of travel: its place across its lane (robots.lane_spread)
    lane_start: Array | None = None  # m, the lane-centre points the route is planned between
    lane_goal: Array | None = None
    path: Array | None = None  # m, (n, 2): its global path as given (a stream's), not planned


@dataclass(frozen=True)
class SpawnedRobot:
    """A robot that spawned: where from and to, when it was due and when it spawned, and the
    global path it follows (its start and goal as a line in local mode)."""

    start: Array  # m
    goal: Array  # m
    due: float  # s
    spawned_at: float  # s
    path: Array  # m, (m, 2)

    def as_dict(self) -> dict[str, Any]:
        """``start``, ``goal``, ``due``, ``spawned_at`` (the runner's former ``meta`` entry)."""
        return {"start": self.start, "goal": self.goal, "due": self.due,
                "spawned_at": self.spawned_at}


@dataclass
class SpawnLog:
    """What the spawn passes of a run did.

    Attributes:
        pending: the robots not spawned yet, in due order.
        spawned: by robot id (the simulator's), the robots that spawned, in spawn order.
        queue: per spawn pass ``(t s, robots due but still waiting for a free start)``.
    """

    pending: list[PendingSpawn]
    spawned: dict[int, SpawnedRobot] = field(default_factory=dict)
    queue: list[tuple[float, int]] = field(default_factory=list)

    def not_due(self, now: float) -> int:
        """The pending robots due after ``now`` s (the rest are queued)."""
        return sum(p.due > now + 1e-9 for p in self.pending)


def spawn_schedule(scenario: Scenario, rng: np.random.Generator) -> list[PendingSpawn]:
    """Every robot of ``scenario`` with its start, goal and due time, in due order.

    Layouts ``circle`` and ``explicit`` take their points in order; ``streams``
    :func:`stream_schedule`; the junction layout draws
    a random entry and a different one as the goal per robot from ``rng``, and with
    ``robots.lane_spread`` a place across the lane (drawn only then, so that a run without
    spread keeps its draws).
    """
    s, r = scenario, scenario.robots
    if r.layout == "streams":
        return stream_schedule(scenario)
    starts, goals = s.spawn_candidates()
    rate = r.spawn_rate
    due = (np.arange(r.count) / rate) if rate > 0 else np.zeros(r.count)
    if r.layout in ("circle", "explicit"):
        return [PendingSpawn(starts[i], goals[i], float(due[i])) for i in range(r.count)]
    # lane spread (junction layout: rows of the entries): right of a robot heading out of
    # entry k is across[k]; heading in, -across[k]
    across = right_of(s.map.entry_directions()) if r.lane_spread > 0 else None
    out = []
    for i in range(r.count):  # a random entry, and a different one as the goal
        a = int(rng.integers(len(starts)))
        b = int(rng.integers(len(goals) - 1))
        b += b >= a
        p = PendingSpawn(starts[a], goals[b], float(due[i]))
        if across is not None:  # drawn only then: a run without spread keeps its draws
            # o m right of travel on both lanes (the route is offset when it is planned)
            o = float(rng.uniform(-0.5, 0.5)) * r.lane_spread
            p = PendingSpawn(p.start - o * across[a], p.goal + o * across[b], p.due, o,
                             p.start, p.goal)
        out.append(p)
    return out


def stream_schedule(scenario: Scenario) -> list[PendingSpawn]:
    """The streams layout: robot ``k`` of stream ``i`` due at ``delay_i + k · period_i``,
    on its stream's polyline (start → waypoints, metres), in due order (ties: stream order,
    then ``k``). No random draw."""
    out = []
    for stream, path in zip(scenario.robots.streams, scenario.stream_paths(), strict=True):
        for t in stream.due_times():
            out.append(PendingSpawn(path[0].copy(), path[-1].copy(), t, path=path.copy()))
    return sorted(out, key=lambda p: p.due)  # (a stable sort: ties keep stream order)


def _free(robots: list[Any], point: Array, radius: float) -> bool:
    for rob in robots:
        if np.linalg.norm(rob.state[:2] - point) < rob.radius + radius + SPAWN_CLEARANCE:
            return False
    return True


def spawn_pass(
    sim: Any,
    log: SpawnLog,
    radius: float,
    route: Callable[[PendingSpawn], Array | None],
) -> None:
    """Spawn into ``sim`` every pending robot of ``log`` that is due and whose start is free
    (queue order), planning its global path with ``route``.

    The queue's rule: a robot due at ``t`` spawns at the first timestep from ``t`` on at
    which no robot's bounding circle (including one spawned in the same pass) comes within
    0.5 m of its own at its start; robots queued at the same start leave in due order, a
    robot at a free start does not wait for one at a blocked start. The number still waiting
    after the pass is appended to ``log.queue``.
    """
    still: list[PendingSpawn] = []
    taken: list[Array] = []
    now = sim.time + 1e-9
    # starts found occupied in this pass stay occupied (a pass only adds robots), so each
    # start is tested against the robots at most once however long its queue
    blocked: set[tuple[float, float]] = set()
    for k, p in enumerate(log.pending):
        if p.due > now:  # the queue is in due order: the rest are not due either
            still.extend(log.pending[k:])
            break
        start = (float(p.start[0]), float(p.start[1]))
        ok = start not in blocked and _free(sim.robots, p.start, radius)
        if not ok:
            blocked.add(start)
        ok = ok and all(
            np.linalg.norm(p.start - q) >= 2 * radius + SPAWN_CLEARANCE for q in taken
        )
        if not ok:
            still.append(p)
            continue
        path = route(p) if p.path is None else p.path
        rid = sim.spawn(p.start, p.goal, path=path)
        line = np.stack([p.start, p.goal]) if path is None else np.asarray(path)
        log.spawned[rid] = SpawnedRobot(p.start, p.goal, p.due, sim.time, line)
        taken.append(p.start)
    log.pending = still
    waiting = 0
    for p in still:  # in due order
        if p.due > now:
            break
        waiting += 1
    log.queue.append((round(sim.time, 9), waiting))
