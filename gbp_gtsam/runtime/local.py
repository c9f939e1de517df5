"""The per-robot planner in one process: the coordinator's side of a timestep shared by
every runtime (:class:`CoordinatedGBP`), and :class:`PerRobotGBP`, whose robots exchange
their messages in memory (no transport, no faults).

A runtime is a :class:`~gbp_gtsam.scenarios.simulation.solvers.TimestepSolver` of a
:class:`~gbp_gtsam.scenarios.simulation.simulator.Simulator`: the Simulator stays the team
(spawns, who is in range, radios, motion, arrival, recording), and each robot plans on its
own (:class:`~gbp_gtsam.runtime.robot.RobotPlanner`) from what the team tells it at the
start of a timestep (:class:`RobotCommand`: its state, horizon state and neighbours).
:func:`per_robot_simulator` is a Simulator solved this way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NotRequired, TypeAlias, TypedDict

import numpy as np
import numpy.typing as npt

from gbp_gtsam.factors import DistanceField
from gbp_gtsam.runtime.robot import Neighbour, RobotPlanner, check_supported
from gbp_gtsam.scenarios.planning.config import PlannerConfig
from gbp_gtsam.scenarios.simulation.simulator import Links, Simulator

Array = np.ndarray
IntArray: TypeAlias = npt.NDArray[np.int64]


class RobotInit(TypedDict):
    """A new robot's starting point (:attr:`RobotCommand.init`)."""

    mean: Array
    segments: IntArray
    iterations: int
    radius: float
    path: NotRequired[Array]


@dataclass(frozen=True)
class RobotCommand:
    """What a robot is told at the start of timestep ``step``.

    ``state``, ``horizon`` ``(4,)``; ``neighbours``: its links this timestep. A robot new
    to its runtime (first timestep, or restarted) also gets ``init``: ``{"mean" (K, 4),
    "segments" (K,), "iterations" (), "radius" (), "path" (n, 2) or absent}``.
    """

    rid: int
    step: int
    state: Array
    horizon: Array
    neighbours: tuple[Neighbour, ...]
    init: RobotInit | None = None


class CoordinatedGBP:
    """GBP with every robot planning on its own: the coordinator's side of a timestep
    (commands out, plans back); subclasses implement :meth:`plan_robots`."""

    def __init__(self) -> None:
        #: robot ids whose planner holds state (not new to the runtime)
        self.started: set[int] = set()

    def solve(self, team: Simulator, links: Links) -> Array:
        check_supported(team.cfg)
        cmds = commands(team, links, self.started)
        gone = self.started - {c.rid for c in cmds}
        results = self.plan_robots(team, cmds, gone)
        means = []
        for r, c in zip(team.robots, cmds, strict=True):
            res = results.get(c.rid)
            if res is None:  # the robot did not answer: it follows its last plan
                means.append(np.array(r.mean, dtype=float))
                self.started.discard(c.rid)
                continue
            mean, segments, iterations = res
            means.append(mean)
            if r.segments is not None:
                r.segments = np.array(segments, dtype=np.int64)
            r.iterations = int(iterations)
            self.started.add(c.rid)
        self.started -= gone
        return np.stack(means) if means else np.zeros((0, team.K, 4))

    def plan_robots(
        self, team: Simulator, cmds: list[RobotCommand], gone: set[int]
    ) -> dict[int, tuple[Array, Array, int]]:
        """Run the timestep of every robot of ``cmds`` (forget the robots ``gone``);
        per robot id its means ``(K, 4)``, segments ``(K,)`` and iteration count."""
        raise NotImplementedError

    def result_metrics(self) -> dict[str, Any]:
        """What the runtime adds to a run's metrics (nothing here)."""
        return {}

    def close(self) -> None:
        """Release what the runtime holds (nothing here)."""


def commands(team: Simulator, links: Links, started: set[int]) -> list[RobotCommand]:
    """Per robot of ``team`` (slot order) its command for this timestep; robots not in
    ``started`` get their ``init``."""
    robots = team.robots
    nb: dict[int, list[Neighbour]] = {r.rid: [] for r in robots}
    term = team.model.pairs[0]  # the inter-robot factor (check_supported)
    radii = np.array([r.radius for r in robots])
    reach = term.pair_params(radii[links.a], radii[links.b])[str(term.reach)]
    for a, b, up, d_safe in zip(links.a, links.b, links.up, reach, strict=True):
        ra, rb = robots[int(a)], robots[int(b)]
        # a copy created while its link is down first looks where the other robot is
        # (the batched planner's rule); a kept copy ignores it
        seen = None if up else np.array(rb.mean[1:], dtype=float)
        nb[ra.rid].append(Neighbour(rb.rid, bool(up), float(d_safe), seen))
    out = []
    for r in robots:
        init: RobotInit | None = None
        if r.rid not in started:
            init = {
                "mean": np.array(r.mean, dtype=float),
                "segments": (
                    np.zeros(team.K, np.int64)
                    if r.segments is None
                    else np.array(r.segments, dtype=np.int64)
                ),
                "iterations": int(r.iterations),
                "radius": float(r.radius),
            }
            if r.path is not None:
                init["path"] = np.array(r.path, dtype=float)
        out.append(
            RobotCommand(
                r.rid,
                team.step_index,
                np.array(r.state, dtype=float),
                np.array(r.horizon, dtype=float),
                tuple(nb[r.rid]),
                init,
            )
        )
    return out


class PerRobotGBP(CoordinatedGBP):
    """Per-robot planners exchanging their messages in memory, all in lockstep."""

    def __init__(self) -> None:
        super().__init__()
        self.planners: dict[int, RobotPlanner] = {}

    def plan_robots(
        self, team: Simulator, cmds: list[RobotCommand], gone: set[int]
    ) -> dict[int, tuple[Array, Array, int]]:
        for rid in gone:
            self.planners.pop(rid, None)
        for c in cmds:
            p = self.planners.get(c.rid)
            init = c.init
            if p is None or init is not None:
                if init is None:
                    raise TypeError(f"robot {c.rid} is new to the runtime: its command needs init")
                p = self.planners[c.rid] = RobotPlanner(
                    team.cfg, c.rid, init["radius"], team.field, init.get("path")
                )
            if not init:
                p.begin(c.state, c.horizon, list(c.neighbours))
            else:
                p.begin(
                    c.state,
                    c.horizon,
                    list(c.neighbours),
                    init.get("mean"),
                    init.get("segments"),
                    init.get("iterations"),
                )
        ps = [self.planners[c.rid] for c in cmds]
        internal, external = ps[0].internal, ps[0].external
        for run_i, run_e in zip(internal, external, strict=True):
            if run_i:
                for p in ps:
                    p.internal_pass()
            if run_e:
                out = {p.rid: p.outgoing() for p in ps}  # all post, then all receive
                for p in ps:
                    p.external_pass(
                        {src: out[src][p.rid] for src, ln in p.links.items() if ln.up}
                    )
        return {p.rid: (p.mean.copy(), p.segments.copy(), p.iterations) for p in ps}


def per_robot_simulator(
    config: PlannerConfig,
    field: DistanceField | None = None,
    bounds: tuple[float, float, float, float] | None = None,
) -> Simulator:
    """A :class:`Simulator` whose robots plan on their own, in memory (:class:`PerRobotGBP`);
    raises ValueError for options the per-robot planner does not implement."""
    check_supported(config)
    return Simulator(config, field, bounds, solver=PerRobotGBP())


#: the 0.1 name of :func:`per_robot_simulator` (it was a Simulator subclass)
PerRobotSimulator = per_robot_simulator
