"""ORCA baseline: robots follow their global paths' waypoints with RVO2's velocity obstacles.

The paper argues against ORCA (Optimal Reciprocal Collision Avoidance, van den Berg et
al.): it adjusts each robot's velocity instantaneously, without a planning horizon, and is
said to give jerky trajectories in dense scenes. ``mode = "orca"`` runs it on the same
scenarios, global paths, spawn queue and metrics as the GBP modes (WT/PT), so the claim can
be measured (``mean_squared_jerk_*`` in ``metrics.json``, :mod:`.metrics`).

The stepping uses the ``pyrvo`` bindings of the RVO2 C++ library (optional extra
``gbp_gtsam[orca]``). Per timestep ``dt`` (the scenario's ``planning.dt``):

1. each robot's preferred velocity points at its current waypoint: speed ``v_target``
   toward an intermediate waypoint, ``min(v_target, d / dt)`` toward the goal (distance
   ``d``), so it stops on it instead of overshooting; plus a seeded random perturbation
   of at most ``perturbation`` m/s in a uniform direction (RVO2's own examples do this:
   without it a perfectly symmetric scene such as the circle swap deadlocks at the centre);
2. RVO2 computes every robot's new velocity (ORCA half-planes against the neighbours within
   ``neighbor_dist`` and the map's obstacles, speed at most ``max_speed``) and moves it by
   ``velocity · dt``;
3. a robot's waypoint moves on when the robot is within ``waypoint_threshold`` of it, or
   has passed it (its projection on the current segment lies beyond the segment's end):
   the same two rules as the GBP tracking factor's ``radius_or_passed``, applied to
   the robot's position (ORCA has no horizon state);
4. a robot has arrived when it is within ``robots.arrive_tol`` of its goal (its radius when
   left out), as in the GBP simulator; where the GBP rule reads a planned variable
   (``robots.arrive_variable`` = k), ORCA reads its own prediction of that moment: its
   position plus its velocity times variable k's time ahead (``arrive_lead``). With
   ``despawn`` it leaves, else it stays at its goal as an agent. With ``robots.arrive_rule
   = "exit_line"`` it has arrived when it crosses its goal's exit cross-section instead,
   its path going on to the exit's run-out point (the GBP simulator's rule);

Obstacles are the map's exact geometry as RVO2 polygons: every obstacle box
(:attr:`Map.obstacle_boxes`: tile walls merged, plus extra boxes) and polygon
counter-clockwise, and for a walled map (tile maps) the bounds as a clockwise polygon
(RVO2's convention for a region the agents stay inside).

ORCA has no radios: ``planning.comms_failure`` (γ) does not apply (it is rejected when
non-zero) and ``r_comms`` is not used (ORCA's sensing range is ``neighbor_dist``).

Differences from an ideal ORCA that matter for the comparison: RVO2 computes in 32-bit
floats (positions are recorded as those floats); RVO2 has no way to remove an agent, so a
departed robot is parked far outside the map at speed 0 (out of everyone's range).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np
import numpy.typing as npt

from gbp_gtsam.scenarios.config.timesteps import horizon_timesteps
from gbp_gtsam.scenarios.simulation.guard import Guard
from gbp_gtsam.scenarios.simulation.team import Team
from gbp_gtsam.scenarios.world.exits import ExitLines

if TYPE_CHECKING:
    from gbp_gtsam.scenarios.config.scenario import Scenario
    from gbp_gtsam.scenarios.world import Map

#: Positions, states and polygons (m, m/s).
Array: TypeAlias = npt.NDArray[np.float64]


def _import_rvo() -> Any:
    # Any: pyrvo publishes no type information (pyproject's mypy override)
    try:
        import pyrvo
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError(
            "mode = 'orca' needs the RVO2 bindings: pip install 'gbp_gtsam[orca]' (pyrvo)"
        ) from None
    return pyrvo


@dataclass(frozen=True)
class OrcaConfig:
    """Parameters of the ORCA baseline (SI units).

    Attributes:
        radius: robot radius r (m), as the scenario's.
        agent_radius: the radius ORCA keeps robots apart with (m): ``d_safe / 2``, the same
            safety distance ``safety_multiplier · r`` as the GBP inter-robot factor.
        v_target: preferred speed (m/s); also ORCA's ``max_speed``.
        dt: timestep (s).
        neighbor_dist: how far a robot sees other robots (m).
        max_neighbors: at most this many nearest robots are avoided.
        time_horizon: ORCA's horizon against robots (s).
        time_horizon_obst: ORCA's horizon against obstacles (s).

    Defaults of the last four: RVO2's own circle example (15 m, 10, 10 s), except the
    obstacle horizon, 2 s instead of 10 s: with 10 s robots at 5 m/s crawl into every
    corner (the shipped junction, 40 robots: 11 arrived in 60 s, all 40 with 2 s; measured
    2026-12-18). Not tuned further: the circle swap deadlocks at the centre for many settings
    (docs/reproducing.md, "ORCA baseline").
        waypoint_threshold: a waypoint counts as reached within this (m).
        perturbation: largest random perturbation of the preferred velocity (m/s).
        arrive_tol: arrival distance to the goal (m); None: the robot radius.
        arrive_lead: arrival is read at the position predicted this far ahead (s) at
            the current velocity (0: the current position).
        on_arrival: ``"despawn"`` or ``"stop"``.
        arrive_rule: ``"goal"`` (within ``arrive_tol``) or ``"exit_line"`` (on crossing the
            goal's exit cross-section, the map's :meth:`~Map.exit_lines`), as
            ``robots.arrive_rule``.
        guard_speed_factor: the guard flags a robot faster than this many times v_target.
        guard_margin: the guard flags a robot this far outside the map (m).
        seed: seeds the perturbation's Generator (the run is deterministic given it).
        mode: always ``"orca"`` (for ``metrics.json``).
    """

    radius: float
    agent_radius: float
    v_target: float
    dt: float = 0.1
    neighbor_dist: float = 15.0
    max_neighbors: int = 10
    time_horizon: float = 10.0
    time_horizon_obst: float = 2.0
    waypoint_threshold: float = 1.0
    perturbation: float = 1e-4
    arrive_tol: float | None = None
    arrive_lead: float = 0.0
    on_arrival: str = "despawn"
    arrive_rule: str = "goal"
    guard_speed_factor: float = 3.0
    guard_margin: float = 10.0
    seed: int = 0
    mode: str = "orca"

    def __post_init__(self) -> None:
        for name in (
            "radius",
            "agent_radius",
            "v_target",
            "dt",
            "neighbor_dist",
            "time_horizon",
            "time_horizon_obst",
            "waypoint_threshold",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"OrcaConfig.{name} = {v!r}: expected a finite number > 0")
        if isinstance(self.max_neighbors, bool) or not isinstance(self.max_neighbors, int):
            raise ValueError(f"OrcaConfig.max_neighbors = {self.max_neighbors!r}: expected int")
        if self.max_neighbors < 1:
            raise ValueError(f"OrcaConfig.max_neighbors = {self.max_neighbors}: expected >= 1")
        if self.on_arrival not in ("despawn", "stop"):
            raise ValueError(
                f"OrcaConfig.on_arrival = {self.on_arrival!r}: expected 'despawn' or 'stop'"
            )
        if self.arrive_rule not in ("goal", "exit_line"):
            raise ValueError(
                f"OrcaConfig.arrive_rule = {self.arrive_rule!r}: expected 'goal' or 'exit_line'"
            )
        if not (math.isfinite(self.perturbation) and self.perturbation >= 0):
            raise ValueError(f"OrcaConfig.perturbation = {self.perturbation!r}: expected >= 0")
        if self.arrive_tol is not None and not self.arrive_tol > 0:
            raise ValueError(f"OrcaConfig.arrive_tol = {self.arrive_tol!r}: expected > 0")
        if not (math.isfinite(self.arrive_lead) and self.arrive_lead >= 0):
            raise ValueError(f"OrcaConfig.arrive_lead = {self.arrive_lead!r}: expected >= 0")


def orca_config(scenario: Scenario, **changes: Any) -> OrcaConfig:
    """The :class:`OrcaConfig` of a scenario, with ``changes`` (OrcaConfig fields) applied.

    Raises:
        ValueError: a non-zero ``planning.comms_failure`` (ORCA has no radios), or an
            unknown field in ``changes``.
    """
    r, p = scenario.robots, scenario.planning
    if p.comms_failure:
        raise ValueError(
            f"{scenario.source}: planning.comms_failure = {p.comms_failure}: ORCA has no "
            "radios; expected 0 with mode = 'orca'"
        )
    fields = {f.name for f in dataclasses.fields(OrcaConfig)}
    unknown = sorted(set(changes) - fields)
    if unknown:
        raise ValueError(
            f"mode = 'orca': unknown option {unknown[0]!r}; expected one of "
            f"{', '.join(sorted(fields))}"
        )
    base = OrcaConfig(
        radius=r.radius,
        agent_radius=0.5 * p.safety_multiplier * r.radius,
        v_target=r.v_target,
        dt=p.dt,
        waypoint_threshold=scenario.tracking.waypoint_threshold,
        arrive_tol=r.arrive_tol,
        arrive_lead=_arrive_lead(r.radius, r.v_target, p.horizon, r.arrive_variable),
        on_arrival="despawn" if r.despawn else "stop",
        arrive_rule=r.arrive_rule,
        guard_speed_factor=p.guard_speed_factor,
        seed=scenario.seed,
    )
    return dataclasses.replace(base, **changes)


def _arrive_lead(radius: float, v_target: float, horizon: float, k: int) -> float:
    """How far ahead (s) the GBP horizon's variable ``k`` lies (0 for the current state)."""
    t0, steps = horizon_timesteps(radius, v_target, horizon)
    return float(t0 * steps[k])


def _ccw(vertices: Array) -> Array:
    """``vertices`` ``(v, 2)`` in counter-clockwise order (shoelace sign)."""
    x, y = vertices[:, 0], vertices[:, 1]
    area2 = float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    return vertices if area2 > 0 else vertices[::-1]


def map_obstacles(world: Map) -> list[Array]:
    """The map's obstacles as RVO2 polygons ``(v, 2)`` m: boxes and polygons
    counter-clockwise, and for a walled map its bounds clockwise (agents stay inside)."""
    out: list[Array] = []
    for x0, x1, y0, y1 in np.asarray(world.obstacle_boxes, float).reshape(-1, 4):
        out.append(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))
    for poly in world.polygon_arrays:
        out.append(_ccw(np.asarray(poly, float)))
    if world.walled:
        x0, x1, y0, y1 = world.bounds
        out.append(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])[::-1])
    return out


@dataclass
class OrcaRobot:
    """One ORCA robot (mutable; :class:`OrcaSimulator` owns it).

    Attributes:
        rid: unique id (never reused; also its RVO2 agent number).
        radius: robot radius (m).
        goal: ``(2,)`` m.
        state: ``(4,)`` position (m) and velocity (m/s).
        path: ``(n, 2)`` global path, first point the start, last the goal (with
            ``arrive_rule = "exit_line"``: the run-out point past it).
        waypoint: index into ``path`` of the waypoint it heads for.
        spawned_at, arrived_at: simulation times (s); ``arrived_at`` None until it arrives.
    """

    rid: int
    radius: float
    goal: Array
    state: Array
    path: Array
    waypoint: int = 1
    arrived: bool = False
    spawned_at: float = 0.0
    arrived_at: float | None = None


class OrcaSimulator(Team):
    """ORCA for a team of robots: a :class:`~gbp_gtsam.scenarios.simulation.team.Team` that
    :class:`ScenarioRunner` drives like the GBP simulator (``spawn``, ``step``).

    Args:
        config: the ORCA parameters.
        world: the map (its obstacles become RVO2 polygons); None for none.
    """

    #: where departed robots are parked (m): far outside any map, spaced beyond sight
    PARK = 1.0e5

    def __init__(self, config: OrcaConfig, world: Map | None = None) -> None:
        self.cfg = config
        rvo = _import_rvo()
        c = config
        self._rvo = rvo.RVOSimulator()
        self._rvo.set_time_step(float(c.dt))
        bounds: tuple[float, float, float, float] | None = None
        if world is not None:
            for poly in map_obstacles(world):
                self._rvo.add_obstacle([tuple(map(float, v)) for v in poly])
            self._rvo.process_obstacles()
            xmin, xmax, ymin, ymax = (float(v) for v in world.bounds)
            bounds = (xmin, xmax, ymin, ymax)
        # the GBP-only records (horizons, radio links, LM gaps) stay empty here
        super().__init__(Guard(c.guard_speed_factor, bounds, c.guard_margin))
        self.robots: list[OrcaRobot] = []
        self.finished: list[OrcaRobot] = []
        self._parked = 0
        self.rng = np.random.default_rng(c.seed)
        #: the exits' cross-sections (``arrive_rule = "exit_line"``): the map's
        self.exits = world.exit_lines() if world is not None else ExitLines.empty()
        self._exit_of: dict[int, int] = {}  # robot id -> its exit's row in :attr:`exits`

    # -- robots ------------------------------------------------------------------------
    def spawn(
        self,
        start: Sequence[float] | Array,
        goal: Sequence[float] | Array,
        radius: float | None = None,
        path: Sequence[Sequence[float]] | Array | None = None,
    ) -> int:
        """Add a robot at ``start`` (2,) m that follows ``path`` ``(n, 2)`` (default the
        straight line) to ``goal`` (2,); returns its id.

        Raises:
            ValueError: non-finite input, a path not from ``start`` to ``goal``, or
                bounding circles overlapping another robot.
        """
        r = self.cfg.radius if radius is None else float(radius)
        start = np.asarray(start, float).reshape(-1)
        goal = np.asarray(goal, float).reshape(-1)
        if start.shape != (2,) or goal.shape != (2,):
            raise ValueError(f"start and goal must be (2,) positions, got {start}, {goal}")
        if not (np.all(np.isfinite(start)) and np.all(np.isfinite(goal))):
            raise ValueError(f"start and goal must be finite, got {start}, {goal}")
        path = np.stack([start, goal]) if path is None else np.asarray(path, float)
        if path.ndim != 2 or path.shape[1] != 2 or len(path) < 2 or not np.isfinite(path).all():
            raise ValueError(f"path must be finite (n >= 2, 2) points, got shape {path.shape}")
        if not (np.allclose(path[0], start) and np.allclose(path[-1], goal)):
            raise ValueError(
                f"path must run from start {start.tolist()} to goal {goal.tolist()}, got "
                f"{path[0].tolist()} ... {path[-1].tolist()}"
            )
        for other in self.robots:
            d = float(np.linalg.norm(other.state[:2] - start))
            if d < r + other.radius:
                raise ValueError(
                    f"robot spawned at {start.tolist()} overlaps robot {other.rid} at "
                    f"{other.state[:2].tolist()} (distance {d:.3g} m < {r + other.radius:.3g} m)"
                )
        c = self.cfg
        exit_row = -1
        if c.arrive_rule == "exit_line":  # it drives on past its exit's line (as GBP's)
            exit_row = self.exits.index_of(goal)
            path = np.concatenate([path, self.exits.run_out(exit_row, goal)[None]])
        rid = self._rvo.add_agent(
            (float(start[0]), float(start[1])),
            float(c.neighbor_dist),
            int(c.max_neighbors),
            float(c.time_horizon),
            float(c.time_horizon_obst),
            float(c.agent_radius * r / c.radius),
            float(c.v_target),
            (0.0, 0.0),
        )
        p = self._rvo.get_agent_position(rid)
        rob = OrcaRobot(
            int(rid),
            r,
            goal,
            np.array([p.x, p.y, 0.0, 0.0]),
            path,
            spawned_at=self.time,
        )
        if exit_row >= 0:
            self._exit_of[rob.rid] = exit_row
        self.robots.append(rob)
        return rob.rid

    def _park(self, rob: OrcaRobot) -> None:
        """Take a departed robot's agent out of play (RVO2 cannot delete agents)."""
        k = self._parked
        self._parked += 1
        spacing = 4.0 * (self.cfg.neighbor_dist + self.cfg.agent_radius)
        sim = self._rvo
        sim.set_agent_max_speed(rob.rid, 0.0)
        sim.set_agent_max_neighbors(rob.rid, 0)
        sim.set_agent_pref_velocity(rob.rid, (0.0, 0.0))
        sim.set_agent_velocity(rob.rid, (0.0, 0.0))
        sim.set_agent_position(rob.rid, (self.PARK + k * spacing, self.PARK))

    # -- stepping ----------------------------------------------------------------------
    def _advance_waypoint(self, rob: OrcaRobot) -> None:
        """Move on past every waypoint the robot is within the threshold of, or past."""
        pos = rob.state[:2]
        while rob.waypoint < len(rob.path) - 1:
            a, b = rob.path[rob.waypoint - 1], rob.path[rob.waypoint]
            seg = b - a
            L2 = float(seg @ seg)
            near = float(np.linalg.norm(b - pos)) < self.cfg.waypoint_threshold
            passed = L2 > 0 and float((pos - a) @ seg) >= L2
            if not (near or passed or L2 == 0):
                break
            rob.waypoint += 1

    def _preferred(self, rob: OrcaRobot) -> tuple[float, float]:
        """Preferred velocity (m/s) before the perturbation: toward the waypoint at
        ``v_target``; toward the goal at ``min(v_target, d / dt)``."""
        target = rob.path[rob.waypoint]
        d = target - rob.state[:2]
        dist = float(np.hypot(d[0], d[1]))
        if dist <= 1e-12:
            return 0.0, 0.0
        speed = self.cfg.v_target
        if rob.waypoint == len(rob.path) - 1:
            speed = min(speed, dist / self.cfg.dt)
        return float(d[0] / dist * speed), float(d[1] / dist * speed)

    def step(self) -> None:
        """Advance every robot by ``dt`` (preferred velocities, one RVO2 step)."""
        c = self.cfg
        sim = self._rvo
        n = len(self.robots)
        ang = 2.0 * np.pi * self.rng.random(n)
        mag = c.perturbation * self.rng.random(n)
        for i, rob in enumerate(self.robots):
            self._advance_waypoint(rob)
            vx, vy = self._preferred(rob)
            if vx or vy:
                vx += float(mag[i] * np.cos(ang[i]))
                vy += float(mag[i] * np.sin(ang[i]))
            sim.set_agent_pref_velocity(rob.rid, (vx, vy))
        sim.do_step()
        t_new = self.time + c.dt
        keep = []
        before = np.stack([r.state[:2] for r in self.robots]) if n else np.zeros((0, 2))
        for rob in self.robots:
            p, v = sim.get_agent_position(rob.rid), sim.get_agent_velocity(rob.rid)
            rob.state = np.array([p.x, p.y, v.x, v.y], float)
        if self.robots:
            states = np.stack([r.state for r in self.robots])
            self.guard.check(
                t_new,
                [r.rid for r in self.robots],
                states,
                states[:, None, :],
                c.v_target,
            )
        crossed = np.zeros(n, dtype=bool)
        if c.arrive_rule == "exit_line" and n:
            which = np.array([self._exit_of[r.rid] for r in self.robots], dtype=np.int64)
            after = np.stack([r.state[:2] for r in self.robots])
            crossed = self.exits.crossed(which, before, after)
        for i, rob in enumerate(self.robots):
            tol = rob.radius if c.arrive_tol is None else c.arrive_tol
            ahead = rob.state[:2] + c.arrive_lead * rob.state[2:]
            near = float(np.linalg.norm(rob.goal - ahead)) < tol
            if not rob.arrived and (crossed[i] if c.arrive_rule == "exit_line" else near):
                rob.arrived = True
                rob.arrived_at = round(t_new, 9)
            if rob.arrived and c.on_arrival == "despawn":
                self.finished.append(rob)
                self._park(rob)
            else:
                keep.append(rob)
        self.robots = keep
        self.time = t_new
        self.step_index += 1
        self.record()
