"""Running a :class:`~gbp_gtsam.scenarios.config.Scenario`: spawn, plan, simulate, measure.

``run_scenario(scenario, out)`` builds the map's distance field, the global planner and
the distributed planner (:class:`~gbp_gtsam.scenarios.simulator.Simulator`), spawns the
robots as the scenario's layout says (all at once, or at ``spawn_rate`` per second with
a queue while a spawn point is occupied), runs for ``duration`` seconds or until every
robot has arrived, and writes into ``out``:

* ``metrics.json``: scenario, seed, versions, collisions (inter-robot and environment,
  rising edge), path deviation (RMSE of eq. 6 and the magics formula), makespan,
  per-robot travel times and path lengths, and the distributed-vs-LM gap if recorded;
* ``trajectories.csv``: ``t, robot, x, y, vx, vy`` per timestep and robot;
* ``paths.json``: every robot's start, goal, global path and spawn time;
* ``trajectories.png`` and ``run.gif``: the map, global paths and trajectories;
* ``view.html`` and ``view_data.json``: the browser replay and its data (docs/viewer.md).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gbp_gtsam.provenance import versions
from gbp_gtsam.scenarios.config import Scenario
from gbp_gtsam.scenarios.flow import flow_of, write_flow
from gbp_gtsam.scenarios.guard import FLAGS, RunDivergedError
from gbp_gtsam.scenarios.metrics import compute_run_metrics
from gbp_gtsam.scenarios.simulator import PlannerConfig, Simulator

Array = np.ndarray


def planner_config(scenario: Scenario, solver: str = "gbp", record_gap: bool = False):
    """The :class:`PlannerConfig` of a scenario (SI units)."""
    r, p = scenario.robots, scenario.planning
    return PlannerConfig(
        radius=r.radius,
        v_target=r.v_target,
        T_horizon=p.horizon,
        dt_sim=p.dt,
        r_comms=p.r_comms,
        gamma=p.comms_failure,
        T_I=p.internal_iterations,
        T_E=p.external_iterations,
        schedule=p.schedule,
        sigma_pose=p.sigma_pose,
        sigma_dynamics=p.sigma_dynamics,
        sigma_interrobot=p.sigma_inter_robot,
        sigma_obstacle=p.sigma_obstacle,
        d_obstacle=p.obstacle_distance,
        obstacle_from=p.obstacle_from,
        d_safe_multiplier=p.safety_multiplier,
        seed=scenario.seed,
        solver=solver,
        record_gap=record_gap,
        on_arrival="despawn" if r.despawn else "stop",
        arrive_tol=r.arrive_tolerance if r.arrive_tolerance > 0 else None,
        mode=scenario.mode,
        waypoint_threshold=p.waypoint_threshold,
        sigma_tracking=p.sigma_tracking,
        damping=p.damping,
        inter_robot_damping=None if p.inter_robot_damping < 0 else p.inter_robot_damping,
        obstacle_damping=None if p.obstacle_damping < 0 else p.obstacle_damping,
        horizon_leash=p.horizon_leash,
        warm_start=p.warm_start,
        motion=p.motion,
        guard_speed_factor=p.guard_speed_factor,
        tracking_jacobian=p.tracking_jacobian,
        tracking_switch=p.tracking_switch,
        tracking_corner=p.tracking_corner,
        r_switch=p.r_switch,
        d_a=p.d_a,
        s_v=p.s_v,
        external_updates=p.external_updates,
        horizon_speed=p.horizon_speed,
        start_at_rest=p.start_at_rest,
        tracking_delay=p.tracking_delay,
        down_link=p.down_link,
        link_handshake=p.link_handshake,
        comms_failure_model=p.comms_failure_model,
    )


@dataclass
class _Pending:
    start: Array
    goal: Array
    due: float  # s


@dataclass
class RunRecord:
    """What a run leaves behind (plain data, for metrics, plots and notebooks).

    Attributes:
        times: ``(T,)`` s.
        positions: ``(T, N, 2)`` m, NaN while robot ``n`` is absent.
        velocities: ``(T, N, 2)`` m/s, NaN while absent.
        radii: ``(N,)`` m.
        paths: per robot its global path ``(m, 2)`` (the straight line in local mode).
        starts, goals: ``(N, 2)`` m.
        spawn_times: ``(N,)`` s.
        horizons: per recorded timestep ``(t, robot ids, (n, K, 2) horizon means)``.
        gaps: per timestep the largest |GBP - LM| of the horizon positions (m), if recorded.
        gaps_velocity: the same of the horizon velocities (m/s).
        links: per ``horizons`` entry ``(t, LinkSnapshot)``: links and radios by robot id.
    """

    times: Array
    positions: Array
    velocities: Array
    radii: Array
    paths: list[Array]
    starts: Array
    goals: Array
    spawn_times: Array
    horizons: list = field(default_factory=list)
    gaps: list[float] = field(default_factory=list)
    gaps_velocity: list[float] = field(default_factory=list)
    links: list = field(default_factory=list)


class ScenarioRunner:
    """One run of a scenario; :meth:`run` it, then read :attr:`record`."""

    def __init__(
        self,
        scenario: Scenario,
        solver: str = "gbp",
        record_gap: bool = False,
        **planner: Any,
    ) -> None:
        """``planner``: :class:`PlannerConfig` fields to override (e.g. ``warm_start=False``)."""
        self.scenario = scenario
        self.rng = np.random.default_rng(scenario.seed)
        self.config = dataclasses.replace(planner_config(scenario, solver, record_gap), **planner)
        world = scenario.map
        has_obstacles = world.tiles is not None or world.polygons or world.boxes or world.walled
        self.field = (
            world.distance_field(scenario.planning.map_resolution) if has_obstacles else None
        )
        self.sim = Simulator(self.config, self.field, bounds=tuple(world.bounds))
        #: how the run ended: "completed" (duration or every robot arrived) or
        #: "diverged" (GBP's means went non-finite: the run stopped there)
        self.outcome = "completed"
        self.error: str | None = None
        self.planner = None
        if scenario.mode != "local" and scenario.planner != "straight":
            from gbp_gtsam.scenarios.planners import get_planner

            self.planner = get_planner(scenario.planner)
        self.pending: list[_Pending] = self._schedule_spawns()
        self.paths: dict[int, Array] = {}
        self.meta: dict[int, dict[str, Any]] = {}
        #: per spawn pass ``(t s, robots due but still waiting for a free start)``
        self.queue_log: list[tuple[float, int]] = []

    # -- spawning -----------------------------------------------------------------------
    def _schedule_spawns(self) -> list[_Pending]:
        s, r = self.scenario, self.scenario.robots
        starts, goals = s.spawn_candidates()
        rate = r.spawn_rate
        due = (np.arange(r.count) / rate) if rate > 0 else np.zeros(r.count)
        if r.layout in ("circle", "explicit"):
            return [_Pending(starts[i], goals[i], float(due[i])) for i in range(r.count)]
        out = []
        for i in range(r.count):  # a random entry, and a different one as the goal
            a = int(self.rng.integers(len(starts)))
            b = int(self.rng.integers(len(goals) - 1))
            b += b >= a
            out.append(_Pending(starts[a], goals[b], float(due[i])))
        return out

    def _free(self, point: Array, radius: float) -> bool:
        for rob in self.sim.robots:
            if np.linalg.norm(rob.state[:2] - point) < rob.radius + radius + 0.5:
                return False
        return True

    def _spawn_due(self) -> None:
        """Spawn every pending robot that is due and whose start is free (queue order).

        The queue's rule: a robot due at ``t`` spawns at the first timestep from ``t`` on at
        which no robot's bounding circle (including one spawned in the same pass) comes
        within 0.5 m of its own at its start; robots queued at the same start leave in due
        order, a robot at a free start does not wait for one at a blocked start. The number
        still waiting after the pass is appended to :attr:`queue_log`.
        """
        still = []
        taken: list[Array] = []
        r = self.scenario.robots.radius
        for p in self.pending:
            ok = p.due <= self.sim.time + 1e-9
            ok = ok and self._free(p.start, r)
            ok = ok and all(np.linalg.norm(p.start - q) >= 2 * r + 0.5 for q in taken)
            if not ok:
                still.append(p)
                continue
            path = None
            if self.planner is not None:
                path = self.planner.plan(p.start, p.goal, self.scenario.map, self.rng, r)
            elif self.scenario.mode != "local":
                path = np.stack([p.start, p.goal])
            rid = self.sim.spawn(p.start, p.goal, path=path)
            self.paths[rid] = np.stack([p.start, p.goal]) if path is None else np.asarray(path)
            self.meta[rid] = {
                "start": p.start,
                "goal": p.goal,
                "due": p.due,
                "spawned_at": self.sim.time,
            }
            taken.append(p.start)
        self.pending = still
        now, waiting = self.sim.time + 1e-9, 0
        for p in still:  # in due order
            if p.due > now:
                break
            waiting += 1
        self.queue_log.append((round(self.sim.time, 9), waiting))

    # -- running ------------------------------------------------------------------------
    def done(self) -> bool:
        return not self.pending and all(rob.arrived for rob in self.sim.robots)

    def run(self, steps: int | None = None, progress: Callable[[int, int], None] | None = None):
        """Run ``steps`` timesteps (default: the scenario's duration) or until all arrived."""
        n = steps if steps is not None else math.ceil(self.scenario.duration / self.config.dt_sim)
        self._spawn_due()
        if not self.sim.trajectory:
            self.sim._record()
        for i in range(n):
            try:
                self.sim.step()
            except RunDivergedError as exc:
                self.outcome, self.error = "diverged", str(exc)
                break
            self._spawn_due()
            if progress is not None:
                progress(i + 1, n)
            if self.done():
                if progress is not None:
                    progress(n, n)
                break
        return self.record()

    def record(self) -> RunRecord:
        """The run so far as plain arrays."""
        traj = np.asarray(self.sim.trajectory, dtype=float).reshape(-1, 6)
        times = np.unique(traj[:, 0]) if traj.size else np.zeros(0)
        ids = sorted(self.paths)
        col = {rid: j for j, rid in enumerate(ids)}
        T, N = times.size, len(ids)
        pos = np.full((T, N, 2), np.nan)
        vel = np.full((T, N, 2), np.nan)
        if traj.size:
            ti = np.searchsorted(times, traj[:, 0])
            ci = np.array([col[int(r)] for r in traj[:, 1]])
            pos[ti, ci] = traj[:, 2:4]
            vel[ti, ci] = traj[:, 4:6]
        radius = self.scenario.robots.radius
        return RunRecord(
            times=times,
            positions=pos,
            velocities=vel,
            radii=np.full(N, radius),
            paths=[self.paths[r] for r in ids],
            starts=np.array([self.meta[r]["start"] for r in ids]).reshape(-1, 2),
            goals=np.array([self.meta[r]["goal"] for r in ids]).reshape(-1, 2),
            spawn_times=np.array([self.meta[r]["spawned_at"] for r in ids]),
            horizons=self.sim.horizons,
            gaps=list(self.sim.gaps),
            gaps_velocity=list(self.sim.gaps_velocity),
            links=self.sim.links,
        )


def progress_bar(enabled: bool = True, label: str = "") -> Callable[[int, int], None] | None:
    """A text progress bar on stderr (None when disabled or stderr is not a terminal)."""
    if not enabled or not sys.stderr.isatty():
        return None
    t0 = time.perf_counter()

    def show(i: int, n: int) -> None:
        w = 30
        f = int(w * i / max(n, 1))
        el = time.perf_counter() - t0
        eta = el / i * (n - i) if i else 0.0
        sys.stderr.write(
            f"\r{label}[{'#' * f}{'.' * (w - f)}] {i}/{n}  {el:5.0f}s  eta {eta:4.0f}s"
        )
        if i >= n:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def run_scenario(
    scenario: Scenario,
    out: str | Path | None = None,
    *,
    solver: str = "gbp",
    steps: int | None = None,
    record_gap: bool = False,
    progress: bool = True,
    plots: bool = True,
    gif: bool = True,
    planner: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run ``scenario``; write results into ``out`` (if given); return the metrics dict.

    ``planner``: :class:`PlannerConfig` fields to override beyond the scenario's.
    """
    t0 = time.perf_counter()
    runner = ScenarioRunner(scenario, solver, record_gap, **(planner or {}))
    rec = runner.run(steps, progress_bar(progress, f"{scenario.name} "))
    wall = time.perf_counter() - t0
    m = compute_run_metrics(rec.positions, rec.radii, rec.times, scenario.map, rec.paths)
    arrived = [rob.rid for rob in runner.sim.finished] + [
        rob.rid for rob in runner.sim.robots if rob.arrived
    ]
    status = robot_status(runner)
    guard = runner.sim.guard
    metrics = {
        "scenario": scenario.name,
        "source": scenario.source,
        "mode": scenario.mode,
        "planner": scenario.planner,
        "solver": solver,
        "seed": scenario.seed,
        "robots": len(rec.paths),
        "robots_arrived": len(arrived),
        "robots_not_spawned": len(runner.pending),
        "outcome": runner.outcome,
        "error": runner.error,
        "robots_flagged": len(guard.flagged),
        "flags": {f: sum(f in v for v in guard.flags.values()) for f in FLAGS},
        "guard": {
            "speed_factor": guard.speed_factor,
            "margin_m": guard.margin,
            "events": [dataclasses.asdict(e) for e in guard.events],
        },
        "max_speed": max((x["max_speed"] for x in status if x["max_speed"] is not None),
                         default=None),
        "robot_status": status,
        "steps": runner.sim.step_index,
        "simulated_s": round(runner.sim.time, 9),
        "wall_time_s": wall,
        "versions": versions(),
        "scenario_config": scenario.to_dict(),
        "planner_config": dataclasses.asdict(runner.config),
        **m.to_dict(),
        "gap_max": max(rec.gaps) if rec.gaps else None,
        "gaps": rec.gaps or None,
        "gap_velocity_max": max(rec.gaps_velocity) if rec.gaps_velocity else None,
        "gaps_velocity": rec.gaps_velocity or None,
    }
    flow = flow_of(runner)
    metrics["flow"] = flow.summary()
    if out is not None:
        write_results(Path(out), scenario, rec, metrics, plots=plots, gif=gif, progress=progress)
        write_flow(Path(out), flow, plot=plots, title=scenario.name)
    return metrics


def robot_status(runner: ScenarioRunner) -> list[dict[str, Any]]:
    """Per robot (in id order, the order of ``RunRecord``'s columns): whether and when it
    arrived, its largest speed (m/s) and the guard's flags (plus ``"not_arrived"``)."""
    sim = runner.sim
    robots = {r.rid: r for r in (*sim.finished, *sim.robots)}
    out = []
    for j, rid in enumerate(sorted(runner.paths)):
        r = robots.get(rid)
        flags = list(sim.guard.flags.get(rid, []))
        arrived = bool(r is not None and r.arrived)
        if not arrived:
            flags.append("not_arrived")
        out.append(
            {
                "robot": j,
                "rid": rid,
                "arrived": arrived,
                "arrival_time": None if r is None else r.arrived_at,
                "max_speed": sim.guard.max_speed.get(rid),
                "flags": flags,
            }
        )
    return out


def write_results(
    out: Path,
    scenario: Scenario,
    rec: RunRecord,
    metrics: dict,
    plots: bool,
    gif: bool,
    progress: bool = False,
) -> None:
    """``metrics.json``, ``trajectories.csv``, ``paths.json``, PNG and GIF into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(_jsonable(metrics), indent=2, allow_nan=False))
    rows = []
    for j in range(rec.positions.shape[1]):
        present = ~np.isnan(rec.positions[:, j, 0])
        for t, p, v in zip(
            rec.times[present], rec.positions[present, j], rec.velocities[present, j], strict=True
        ):
            rows.append((t, j, p[0], p[1], v[0], v[1]))
    rows.sort()
    np.savetxt(
        out / "trajectories.csv",
        np.array(rows).reshape(-1, 6),
        delimiter=",",
        header="t,robot,x,y,vx,vy",
        comments="",
        fmt=["%.4f", "%d", "%.6f", "%.6f", "%.6f", "%.6f"],
    )
    paths = [
        {
            "robot": j,
            "start": rec.starts[j].tolist(),
            "goal": rec.goals[j].tolist(),
            "spawned_at": float(rec.spawn_times[j]),
            "path": np.asarray(rec.paths[j]).tolist(),
        }
        for j in range(len(rec.paths))
    ]
    (out / "paths.json").write_text(json.dumps(paths, indent=1))
    if plots:
        from gbp_gtsam import viz

        viz.plot_run(scenario.map, rec, out / "trajectories.png", title=_title(scenario, metrics))
        if gif and rec.horizons:
            viz.animate_run(
                scenario.map,
                rec,
                out / "run.gif",
                radius=scenario.robots.radius,
                title=f"{scenario.name}: {scenario.mode.upper()}, {scenario.planner}",
                progress=progress_bar(progress, "run.gif "),
            )
        from gbp_gtsam.viewer import write_run_view

        write_run_view(out, scenario, rec, _jsonable(metrics))


def _title(scenario: Scenario, metrics: dict) -> str:
    return (
        f"{scenario.name}: {scenario.mode.upper()}, {scenario.planner}, "
        f"{metrics['robots']} robots; collisions {metrics['inter_robot_collisions']} "
        f"inter-robot, {metrics['environment_collisions']} env; "
        f"PPD RMSE {metrics['ppd_rmse']:.2f} m"
    )


def _jsonable(x: Any) -> Any:
    """Replace NaN/inf by None and numpy scalars/arrays by Python data."""
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
