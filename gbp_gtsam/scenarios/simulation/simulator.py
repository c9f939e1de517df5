"""The distributed GBP planner's timestep, as one run flows: scenario → robots → links →
engine → means → motion → record.

:class:`Simulator` is the world of a GBP run (a
:class:`~gbp_gtsam.scenarios.simulation.team.Team`):
robots spawn into it (:meth:`Simulator.spawn`); each :meth:`Simulator.step` draws the radios
and links (:mod:`gbp_gtsam.scenarios.planning.links`), plans every robot's horizon on the batched
engine (:mod:`gbp_gtsam.scenarios.planning.batched`, or the centralised joint graph of
:mod:`gbp_gtsam.scenarios.planning.joint` with ``solver = "lm"``: a
:class:`~gbp_gtsam.scenarios.simulation.solvers.TimestepSolver`), moves the robots along
their plans (:mod:`gbp_gtsam.scenarios.simulation.motion`), and records the timestep.

The distributed solve is one method, :meth:`Simulator.solve_timestep`: the per-robot
runtimes (:mod:`gbp_gtsam.runtime`) and the tests' reference planner replace it and keep
the rest of the world.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypeAlias

import gtsam
import numpy as np
import numpy.typing as npt

from gbp_gtsam.factors import DistanceField, FactorKind
from gbp_gtsam.scenarios.planning.batched import TeamEngine
from gbp_gtsam.scenarios.planning.config import PlannerConfig
from gbp_gtsam.scenarios.planning.joint import (
    joint_graph,
    means_from_values,
    solve_joint,
    variable_key,
)
from gbp_gtsam.scenarios.planning.links import Links, draw_radios, find_links
from gbp_gtsam.scenarios.planning.robots import (
    Robot,
    check_path,
    initial_horizon,
    initial_on_path,
    interpolate,
    step_dts,
)
from gbp_gtsam.scenarios.planning.terms import horizon_model
from gbp_gtsam.scenarios.simulation.guard import Guard, RunDivergedError
from gbp_gtsam.scenarios.simulation.motion import advance_horizons, at_goal, plan_increment
from gbp_gtsam.scenarios.simulation.recording import EMPTY, link_snapshot
from gbp_gtsam.scenarios.simulation.solvers import SOLVERS, TimestepSolver
from gbp_gtsam.scenarios.simulation.team import Team
from gbp_gtsam.scenarios.world.exits import ExitLines
from gbp_gtsam.solvers.engine import GBPDivergenceError, GBPEngine

#: States, means and paths (m, m/s).
Array: TypeAlias = npt.NDArray[np.float64]
#: Radio states ``(N,)`` (True = on).
BoolArray: TypeAlias = npt.NDArray[np.bool_]

__all__ = ["Links", "PlannerConfig", "Simulator", "solve_joint"]



class Simulator(Team):
    """Distributed GBP planning for a team of robots (see the module docstring).

    Args:
        config: the planner's parameters.
        field: optional :class:`DistanceField` of the obstacles.
        bounds: ``(xmin, xmax, ymin, ymax)`` m of the map, for the guard (default: the
            field's extent).
        solver: how a timestep is solved (default: ``SOLVERS[config.run.solver]``, see
            :mod:`~gbp_gtsam.scenarios.simulation.solvers`).
    """

    def __init__(
        self,
        config: PlannerConfig,
        field: DistanceField | None = None,
        bounds: tuple[float, float, float, float] | None = None,
        solver: TimestepSolver | None = None,
    ) -> None:
        if bounds is None and field is not None:
            xmin, xmax, ymin, ymax = (float(v) for v in field.extent)
            bounds = (xmin, xmax, ymin, ymax)
        # the guard flags robots whose state is not physical (simulation/guard.py)
        p = config.planning
        super().__init__(Guard(p.guard_speed_factor, bounds, p.guard_margin))
        self.cfg = config
        self.field = field
        self.t0, self.steps = config.timesteps()
        self.K = int(self.steps.size)
        self.dts = step_dts(self.t0, self.steps)
        self.rng = np.random.default_rng(config.run.seed)
        self.robots: list[Robot] = []
        self.finished: list[Robot] = []
        self._next_rid = 0
        self._pair_codes = np.zeros(0, dtype=np.int64)  # ordered pairs with a factor
        self.radio = np.ones(0, dtype=bool)
        self._snapshot = EMPTY  # the last plan's links and radios (recording.py)
        #: the robots' horizon graph (anchors, dynamics, the terms: obstacle, tracking,
        #: inter-robot and the configuration's own factors)
        self.model = horizon_model(config, field)
        #: the batched GBP engine of the robots (kept across timesteps)
        self.team = TeamEngine(config, self.model, self.dts)
        #: what solves a timestep (simulation/solvers.py)
        self.solver: TimestepSolver = solver if solver is not None else SOLVERS[config.run.solver]()
        #: the exits' cross-sections (``robots.arrive_rule = "exit_line"``, :meth:`set_exits`)
        self.exits = ExitLines.empty()
        self._exit_of: dict[int, int] = {}  # robot id -> its exit's row in :attr:`exits`
        self._aim: dict[int, Array] = {}  # local mode, exit_line: robot id -> its run-out

    @property
    def engine(self) -> GBPEngine | None:
        """The batched engine of the last GBP solve (None before it)."""
        return self.team.engine

    @property
    def tracking(self) -> FactorKind | None:
        """The tracking factor of the last GBP solve (mode ``pt``), or None."""
        return self.team.tracking

    # -- robots ------------------------------------------------------------------------
    def set_exits(self, exits: ExitLines) -> None:
        """The exits' cross-sections the robots leave by with ``robots.arrive_rule =
        "exit_line"`` (e.g. :meth:`Map.exit_lines`); set before the first spawn."""
        if self._next_rid:
            raise ValueError("Simulator.set_exits: set the exits before the first spawn")
        self.exits = exits

    def spawn(
        self,
        start: Sequence[float] | Array,
        goal: Sequence[float] | Array,
        radius: float | None = None,
        path: Sequence[Sequence[float]] | Array | None = None,
    ) -> int:
        """Add a robot at ``start`` (2,) heading for ``goal`` (2,); returns its id.

        ``path`` ``(n, 2)`` is its global path (first point ``start``, last ``goal``); in
        ``wt``/``pt`` mode without one the path is the straight line. In ``local`` mode a
        path is ignored.

        With ``robots.arrive_rule = "exit_line"`` its goal must lie on one of :attr:`exits`'
        cross-sections: it arrives when it crosses that one.

        Raises:
            ValueError: non-finite input, a malformed path, bounding circles overlapping
                another robot, or (exit_line) a goal on no exit's cross-section.
        """
        r = self.cfg.robots.radius if radius is None else float(radius)
        start = np.asarray(start, dtype=float).reshape(-1)
        goal = np.asarray(goal, dtype=float).reshape(-1)
        if start.shape != (2,) or goal.shape != (2,):
            raise ValueError(f"start and goal must be (2,) positions, got {start}, {goal}")
        if not (np.all(np.isfinite(start)) and np.all(np.isfinite(goal))):
            raise ValueError(f"start and goal must be finite, got {start}, {goal}")
        if r <= 0:
            raise ValueError(f"radius must be positive, got {r}")
        for other in self.robots:
            d = float(np.linalg.norm(other.state[:2] - start))
            if d < r + other.radius:
                raise ValueError(
                    f"robot spawned at {start.tolist()} overlaps robot {other.rid} at "
                    f"{other.state[:2].tolist()} (distance {d:.3g} m < {r + other.radius:.3g} m)"
                )
        exit_row = -1
        if self.cfg.robots.arrive_rule == "exit_line":  # it drives on past its exit's line
            exit_row = self.exits.index_of(goal)
        rob = self._new_robot(r, start, goal, path, exit_row)
        if exit_row >= 0:
            self._exit_of[rob.rid] = exit_row
        self._next_rid += 1
        self.robots.append(rob)
        return rob.rid

    def _new_robot(
        self,
        r: float,
        start: Array,
        goal: Array,
        path: Sequence[Sequence[float]] | Array | None,
        exit_row: int,
    ) -> Robot:
        """The robot :meth:`spawn` adds; with an exit (``exit_row >= 0``) its route goes on
        past ``goal`` to the exit's run-out point (:meth:`ExitLines.run_out`), so that it
        crosses the exit's line at speed instead of slowing onto it."""
        cfg = self.cfg
        if cfg.run.mode == "local":
            aim = goal if exit_row < 0 else self.exits.run_out(exit_row, goal)
            current, horizon = initial_horizon(
                start,
                aim,
                cfg.robots.v_target,
                cfg.planning.horizon,
                start_velocity=not cfg.planning.start_at_rest,
            )
            if exit_row >= 0:
                self._aim[self._next_rid] = aim
            return Robot(
                self._next_rid,
                r,
                goal,
                current,
                horizon,
                interpolate(current, horizon, self.steps),
                spawned_at=self.time,
            )
        path = check_path(np.stack([start, goal]) if path is None else path, start, goal)
        if exit_row >= 0:
            path = np.concatenate([path, self.exits.run_out(exit_row, goal)[None]])
        current, horizon, means, waypoint, seg = initial_on_path(
            path,
            cfg.robots.v_target,
            cfg.planning.horizon,
            self.steps,
            start_velocity=not cfg.planning.start_at_rest,
        )
        return Robot(
            self._next_rid,
            r,
            goal,
            current,
            horizon,
            means,
            path=path,
            waypoint=waypoint,
            segments=seg.astype(np.int64),
            spawned_at=self.time,
        )

    # -- one timestep ------------------------------------------------------------------
    def step(self) -> None:
        """Advance the simulation by ``dt``: :meth:`plan`, move the robots, record."""
        self.plan()
        self._advance()
        self.time += self.cfg.planning.dt
        self.step_index += 1
        self.record()

    def current_links(self) -> Links:
        """This timestep's links from the robots' positions and :attr:`radio` (a new pair
        needs both radios on when ``link_handshake`` is set; see :func:`find_links`)."""
        rid = np.array([r.rid for r in self.robots], dtype=np.int64)
        pos = np.stack([r.state[:2] for r in self.robots]) if self.robots else np.zeros((0, 2))
        existing = self._pair_codes if self.cfg.planning.link_handshake else None
        links = find_links(pos, rid, self.cfg.planning.r_comms, self.radio, existing)
        self._pair_codes = links.code  # (empty below two robots)
        return links

    def radios(self, n: int) -> BoolArray:
        """This timestep's radios ``(n,)`` (True = on), drawn with the communication failure
        rate γ from the simulator's generator (see :func:`draw_radios`)."""
        p = self.cfg.planning
        return draw_radios(self.rng, n, p.comms_failure, p.comms_failure_model)

    def plan(self) -> None:
        """This timestep's solve (radios, links, GBP or LM); sets every robot's ``mean``."""
        cfg = self.cfg
        N = len(self.robots)
        self.radio = self.radios(N)
        links = self.current_links()
        rid = np.array([r.rid for r in self.robots])
        self._snapshot = link_snapshot(rid, links.a, links.b, links.up, self.radio)
        if not N:
            return
        means = self._solve_guarded(links)
        if cfg.run.record_gap:
            graph, values = self.joint_graph(means)
            ref = self.means_from_values(solve_joint(graph, values))
            diff = np.abs(ref - means)
            self.gaps.append(float(diff[:, :, :2].max()))
            self.gaps_velocity.append(float(diff[:, :, 2:].max()))
        for r, mu in zip(self.robots, means, strict=True):
            r.mean = mu

    def _solve_guarded(self, links: Links) -> Array:
        """:meth:`solve_timestep`; a GBP divergence flags its robots and stops the run
        (:class:`RunDivergedError`)."""
        N = len(self.robots)
        try:
            return self.solve_timestep(links)
        except GBPDivergenceError as exc:
            slots = sorted({int(k) // self.K for k in exc.keys if 0 <= k < N * self.K})
            rids = np.array([self.robots[i].rid for i in slots], dtype=np.int64)
            states = np.full((rids.size, 4), np.nan)
            self.guard.check(self.time, rids, states, np.full((rids.size, 1, 4), np.nan), 1.0)
            raise RunDivergedError(
                f"GBP diverged at t = {self.time:g} s (robots {rids.tolist()}): {exc}",
                rids=tuple(rids.tolist()),
                time=self.time,
            ) from exc

    def solve_timestep(self, links: Links) -> Array:
        """The solve of one timestep: the robots' means ``(N, K, 4)``, by :attr:`solver`.

        A runtime that plans each robot on its own overrides this and keeps the rest of the
        world."""
        return self.solver.solve(self, links)

    def _advance(self) -> None:
        """Move every robot along its plan and its horizon toward its waypoint; check the
        guard; mark arrivals (and drop arrived robots with ``despawn``)."""
        cfg = self.cfg
        robots = self.robots
        if not robots:
            return
        means = np.stack([r.mean for r in robots])
        p = cfg.planning
        increment = plan_increment(means, self.t0 * self.steps, p.dt, p.motion)
        state = np.stack([r.state for r in robots]) + increment
        hor = np.stack([r.horizon[:2] for r in robots])
        target = np.stack([
            self._aim.get(r.rid, r.goal) if r.path is None else r.path[r.waypoint]
            for r in robots
        ])
        new_hor = advance_horizons(
            hor,
            target,
            state,
            v_target=cfg.robots.v_target,
            dt=cfg.planning.dt,
            horizon_speed=cfg.planning.horizon_speed,
            leash=cfg.planning.horizon_leash,
            horizon_s=cfg.planning.horizon,
        )
        rids = [r.rid for r in robots]
        self.guard.check(self.time + p.dt, rids, state, means, cfg.robots.v_target)
        arrived = self._arrivals(state, means)
        keep = []
        for i, r in enumerate(robots):
            r.state = state[i]
            r.horizon = new_hor[i]
            if r.path is not None and r.waypoint < len(r.path) - 1:
                gap = np.linalg.norm(r.path[r.waypoint] - r.horizon[:2])
                if gap < cfg.tracking.waypoint_threshold:
                    r.waypoint += 1
            if not r.arrived and arrived[i]:
                r.arrived = True
                r.arrived_at = round(self.time + cfg.planning.dt, 9)
            if r.arrived and cfg.robots.despawn:
                self.finished.append(r)
            else:
                keep.append(r)
        self.robots = keep

    def _arrivals(self, state: Array, means: Array) -> BoolArray:
        """Which robots ``(N,)`` arrive in this timestep's motion to ``state`` ``(N, 4)``
        (``robots.arrive_rule``; ``means`` ``(N, K, 4)``: the plans they moved along)."""
        robots, rb = self.robots, self.cfg.robots
        if rb.arrive_rule == "exit_line":
            before = np.stack([r.state[:2] for r in robots])
            which = np.array([self._exit_of[r.rid] for r in robots], dtype=np.int64)
            crossed: BoolArray = self.exits.crossed(which, before, state[:, :2])
            return crossed
        tol: float | Array | None = rb.arrive_tol
        if tol is None:
            tol = np.array([r.radius for r in robots])
        k = rb.arrive_variable  # 0: the robot's state; else its planned variable k
        where = state if k == 0 else means[:, k]
        return at_goal(where, np.stack([r.goal for r in robots]), tol)

    def record(self) -> None:
        """Record the robots' states, and their horizons and links for animations and the
        viewer."""
        super().record()
        if self.robots:
            t = round(self.time, 9)
            self.horizons.append(
                (
                    t,
                    np.array([r.rid for r in self.robots]),
                    np.stack([r.mean[:, :2] for r in self.robots]),
                )
            )
            self.links.append((t, self._snapshot))

    # -- the solver's share of a run -----------------------------------------------------
    def result_metrics(self) -> dict[str, Any]:
        """What the solver adds to a finished run's metrics (a runtime's block)."""
        return self.solver.result_metrics()

    def close(self) -> None:
        """Stop what the solver runs (a runtime's worker processes)."""
        self.solver.close()

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- what the engine holds ---------------------------------------------------------
    @property
    def inter_robot_copies(self) -> int:
        """How many inter-robot factor copies the current engine holds (one per ordered
        pair of linked robots per horizon step; free slots not counted)."""
        return self.team.inter_robot_copies

    def received(self) -> tuple[Array, Array]:
        """Per inter-robot copy of the current engine, what it last received: incoming
        messages ``(T + d, n)`` (packed precision rows, then information rows) and its
        view of the other robot ``(n, 4)``. A copy's link uses these while it is down."""
        return self.team.received()

    # -- centralised reference ---------------------------------------------------------
    def key(self, slot: int, k: int) -> int:
        """GTSAM key of variable ``k`` of the robot in ``slot`` (``rid * K + k``)."""
        return variable_key(self.robots[slot].rid, k, self.K)

    def joint_graph(
        self, means: Array | None = None
    ) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
        """The joint graph of all robots (see
        :func:`~gbp_gtsam.scenarios.planning.joint.joint_graph`);
        ``means`` ``(N, K, 4)`` (default: the robots' current estimates) are the initial
        values."""
        return joint_graph(self.robots, self.cfg, self.model, self.dts, means)

    def means_from_values(self, values: gtsam.Values) -> Array:
        """The robots' horizon means ``(N, K, 4)`` read from ``values``."""
        return means_from_values(values, self.robots, self.K)
