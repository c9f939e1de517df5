"""Running a :class:`~gbp_gtsam.scenarios.config.scenario.Scenario`: spawn, plan, simulate, measure.

``run_scenario(scenario, out)`` builds the map's distance field, the global planner and
the distributed planner (:class:`~gbp_gtsam.scenarios.simulation.simulator.Simulator`), spawns the
robots as the scenario's layout says (all at once, or at ``spawn_rate`` per second with
a queue while a spawn point is occupied), runs for ``duration`` seconds or until every
robot has arrived, and writes into ``out``:

* ``metrics.json``: scenario, seed, versions, collisions (inter-robot and environment,
  rising edge), path deviation (RMSE of eq. 6 and the magics formula), makespan,
  per-robot travel times and path lengths, and the distributed-vs-LM gap if recorded;
* ``trajectories.csv``: ``t, robot, x, y, vx, vy`` per timestep and robot;
* ``paths.json``: every robot's start, goal, global path and spawn time;
* ``trajectories.png`` and ``run.gif``: the map, global paths and trajectories;
* ``view.html`` and ``view_data.json``: the browser replay and its data (docs/viewer.md);
* ``run_complete.json``: written last, once every other file is in place (its absence
  means the folder is not one complete set of results).

The folder is checked for writability before anything runs (:func:`prepare_output`).
Files are written into a staging folder inside ``out`` and renamed into place; result
files of an earlier run that this run does not rewrite (e.g. ``run.gif`` of a ``--no-gif``
rerun) are removed. Nothing else in ``out`` is touched.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gbp_gtsam.factors import DistanceField
from gbp_gtsam.provenance import versions
from gbp_gtsam.scenarios.config.params import section_of
from gbp_gtsam.scenarios.config.scenario import Scenario
from gbp_gtsam.scenarios.planning.config import PlannerConfig
from gbp_gtsam.scenarios.runs.flow import Flow, flow_of, write_flow
from gbp_gtsam.scenarios.runs.metrics import compute_run_metrics
from gbp_gtsam.scenarios.simulation.guard import FLAGS, RunDivergedError
from gbp_gtsam.scenarios.simulation.simulator import Simulator
from gbp_gtsam.scenarios.simulation.team import World
from gbp_gtsam.scenarios.world import offset_path, right_of

Array = np.ndarray


def planner_config(scenario: Scenario) -> PlannerConfig:
    """The :class:`PlannerConfig` of a scenario (its sections' values; SI units)."""
    return PlannerConfig.from_scenario(scenario)


def with_planner(scenario: Scenario, **planner: Any) -> Scenario:
    """``scenario`` with :class:`PlannerConfig` fields changed (each in its own section).

    Raises:
        ScenarioError: an unknown or renamed name, or a bad value (validated like a file).
    """
    changes = {}
    for name, value in planner.items():
        section = section_of(name)
        changes[f"{section}__{name}" if section else name] = value
    return scenario.replace(**changes) if changes else scenario


@dataclass
class PendingSpawn:
    """A robot of the scenario not spawned yet: where, when, and its place across its lane."""

    start: Array  # m, where the robot spawns (its lane place, when spread)
    goal: Array  # m
    due: float  # s
    offset: float = 0.0  # m, right of travel: its place across its lane (robots.lane_spread)
    lane_start: Array | None = None  # m, the lane-centre points the route is planned between
    lane_goal: Array | None = None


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


#: ``factory(config, field, bounds=...)`` → a :class:`Simulator` (or subclass) for a GBP run
SimulatorFactory = Callable[..., Simulator]


def build_world(
    scenario: Scenario, simulator: SimulatorFactory | None = None
) -> tuple[Any, DistanceField | None, World]:
    """The configuration, distance field and world a run of ``scenario`` uses.

    Mode ``orca``: the ORCA baseline (:class:`~gbp_gtsam.scenarios.simulation.orca.OrcaSimulator`,
    no GBP, no field). Every other mode: the planner's :class:`PlannerConfig`, the map's
    distance field (None without obstacles) and ``simulator(config, field, bounds=...)``
    (default :class:`Simulator`; a runtime passes its own, e.g.
    :func:`gbp_gtsam.runtime.scenario.run_scenario_on`).
    """
    world = scenario.map
    if scenario.mode == "orca":
        if simulator is not None:
            raise ValueError(
                "mode 'orca' runs the ORCA baseline: a simulator factory applies only to the "
                "GBP modes (local, wt, pt)"
            )
        from gbp_gtsam.scenarios.simulation.orca import OrcaSimulator, orca_config

        config = orca_config(scenario)
        return config, None, OrcaSimulator(config, world)
    config = planner_config(scenario)
    field = (
        world.distance_field(scenario.map_spec.resolution) if scenario.has_obstacles() else None
    )
    factory = Simulator if simulator is None else simulator
    return config, field, factory(config, field, bounds=tuple(world.bounds))


class ScenarioRunner:
    """One run of a scenario; :meth:`run` it, then read :attr:`record`."""

    def __init__(
        self,
        scenario: Scenario,
        solver: str | None = None,
        record_gap: bool | None = None,
        simulator: SimulatorFactory | None = None,
        **planner: Any,
    ) -> None:
        """``solver``, ``record_gap`` (None: the scenario's) and ``planner``:
        :class:`PlannerConfig` fields to override (e.g. ``warm_start=False``); the
        overrides land in :attr:`scenario`, validated like a file. ``simulator``: what
        the robots run on (see :func:`build_world`; default the batched GBP
        :class:`Simulator`)."""
        if solver is not None:
            planner["solver"] = solver
        if record_gap is not None:
            planner["record_gap"] = record_gap
        scenario = with_planner(scenario, **planner)
        self.scenario = scenario
        self.rng = np.random.default_rng(scenario.seed)
        self.config, self.field, self.sim = build_world(scenario, simulator)
        #: how the run ended: "completed" (duration or every robot arrived) or
        #: "diverged" (GBP's means went non-finite: the run stopped there)
        self.outcome = "completed"
        self.error: str | None = None
        self.planner = None
        if scenario.mode != "local" and scenario.planner != "straight":
            self.planner = scenario.global_planner()
        self.pending: list[PendingSpawn] = self._schedule_spawns()
        self.paths: dict[int, Array] = {}
        self.meta: dict[int, dict[str, Any]] = {}
        #: per spawn pass ``(t s, robots due but still waiting for a free start)``
        self.queue_log: list[tuple[float, int]] = []

    # -- spawning -----------------------------------------------------------------------
    def _schedule_spawns(self) -> list[PendingSpawn]:
        s, r = self.scenario, self.scenario.robots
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
            a = int(self.rng.integers(len(starts)))
            b = int(self.rng.integers(len(goals) - 1))
            b += b >= a
            p = PendingSpawn(starts[a], goals[b], float(due[i]))
            if across is not None:  # drawn only then: a run without spread keeps its draws
                # o m right of travel on both lanes (the route is offset when it is planned)
                o = float(self.rng.uniform(-0.5, 0.5)) * r.lane_spread
                p = PendingSpawn(p.start - o * across[a], p.goal + o * across[b], p.due, o,
                             p.start, p.goal)
            out.append(p)
        return out

    def _free(self, point: Array, radius: float) -> bool:
        for rob in self.sim.robots:
            if np.linalg.norm(rob.state[:2] - point) < rob.radius + radius + 0.5:
                return False
        return True

    def spawn_due(self) -> None:
        """Spawn every pending robot that is due and whose start is free (queue order).

        The queue's rule: a robot due at ``t`` spawns at the first timestep from ``t`` on at
        which no robot's bounding circle (including one spawned in the same pass) comes
        within 0.5 m of its own at its start; robots queued at the same start leave in due
        order, a robot at a free start does not wait for one at a blocked start. The number
        still waiting after the pass is appended to :attr:`queue_log`.
        """
        still: list[PendingSpawn] = []
        taken: list[Array] = []
        r = self.scenario.robots.radius
        now = self.sim.time + 1e-9
        # starts found occupied in this pass stay occupied (a pass only adds robots), so each
        # start is tested against the robots at most once however long its queue
        blocked: set[tuple[float, float]] = set()
        for k, p in enumerate(self.pending):
            if p.due > now:  # the queue is in due order: the rest are not due either
                still.extend(self.pending[k:])
                break
            start = (float(p.start[0]), float(p.start[1]))
            ok = start not in blocked and self._free(p.start, r)
            if not ok:
                blocked.add(start)
            ok = ok and all(np.linalg.norm(p.start - q) >= 2 * r + 0.5 for q in taken)
            if not ok:
                still.append(p)
                continue
            path = self.route(p)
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
        waiting = 0
        for p in still:  # in due order
            if p.due > now:
                break
            waiting += 1
        self.queue_log.append((round(self.sim.time, 9), waiting))

    def route(self, p: PendingSpawn) -> Array | None:
        """The global path of ``p`` (None in local mode without a planner). A robot placed
        across its lane (``robots.lane_spread``) follows the lane route offset by its place
        with the structured planner; other planners plan from its start to its goal."""
        if self.planner is None:
            return None if self.scenario.mode == "local" else np.stack([p.start, p.goal])
        world = self.scenario.map
        clearance = self.scenario.planning_clearance()  # the radius (+ RRT*'s margin)
        if p.lane_start is None or self.scenario.planner != "sp":
            return self.planner.plan(p.start, p.goal, world, self.rng, clearance)
        route = self.planner.plan(p.lane_start, p.lane_goal, world, self.rng, clearance)
        path = offset_path(route, p.offset)
        path[0], path[-1] = p.start, p.goal  # the same points, without the rounding
        return path

    # -- running ------------------------------------------------------------------------
    def done(self) -> bool:
        """Every robot has spawned and arrived."""
        return not self.pending and all(rob.arrived for rob in self.sim.robots)

    def start(self) -> None:
        """Spawn the robots due now and, before the first timestep, record the initial
        state (what :meth:`run` does first; calling it again only spawns)."""
        self.spawn_due()
        if not self.sim.trajectory:
            self.sim.record()

    def step(self) -> None:
        """One timestep: the simulation plans, moves and records, then the robots that
        became due spawn. Raises :class:`RunDivergedError` when GBP diverged (the robots are
        flagged; :meth:`run` ends the run there with outcome ``"diverged"``)."""
        self.sim.step()
        self.spawn_due()

    def run(
        self,
        steps: int | None = None,
        progress: Callable[[int, int], None] | None = None,
        keep_interrupted: bool = False,
    ):
        """Run until the scenario's duration, every robot has arrived, or ``steps`` timesteps
        (a cap: at most ``min(steps, ceil(duration / dt))``).

        ``keep_interrupted``: a ``KeyboardInterrupt`` (Ctrl-C) stops the run, what was
        simulated up to the last complete timestep is kept and :attr:`outcome` is
        ``"interrupted"`` (default: the interrupt propagates, e.g. to a sweep).
        """
        n = math.ceil(self.scenario.duration / self.scenario.planning.dt)
        if steps is not None:
            n = min(n, steps)
        sim = self.sim
        kept = (0, 0, 0)
        try:
            self.start()
            kept = (len(sim.trajectory), len(sim.horizons), len(sim.links))
            for i in range(n):
                try:
                    self.step()
                except RunDivergedError as exc:
                    self.outcome, self.error = "diverged", str(exc)
                    break
                kept = (len(sim.trajectory), len(sim.horizons), len(sim.links))
                if progress is not None:
                    progress(i + 1, n)
                if self.done():
                    if progress is not None:
                        progress(n, n)
                    break
        except KeyboardInterrupt:
            if not keep_interrupted:
                raise
            # keep whole timesteps only: drop what the interrupted one had recorded
            del sim.trajectory[kept[0] :], sim.horizons[kept[1] :], sim.links[kept[2] :]
            t = sim.trajectory[-1][0] if sim.trajectory else 0.0
            self.outcome = "interrupted"
            self.error = f"interrupted (Ctrl-C) after t = {t:g} s of {self.scenario.duration:g} s"
            if progress is not None:
                sys.stderr.write("\n")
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


def progress_bar(
    enabled: bool = True, label: str = "", interval: float = 30.0
) -> Callable[[int, int], None] | None:
    """Progress on stderr: a bar on a terminal; otherwise one line at every 10 % of the run
    or ``interval`` seconds, whichever comes first (None when disabled)."""
    if not enabled:
        return None
    t0 = time.perf_counter()
    if not sys.stderr.isatty():
        last = {"decile": 0, "t": t0}

        def lines(i: int, n: int) -> None:
            now = time.perf_counter()
            decile = int(10 * i / max(n, 1))
            if decile > last["decile"] or now - last["t"] >= interval or i >= n:
                if i >= n and last.get("done"):
                    return
                last.update(decile=decile, t=now, done=i >= n)
                sys.stderr.write(
                    f"{label.strip() or 'progress'}: {i}/{n} ({100 * i / max(n, 1):.0f} %), "
                    f"{now - t0:.0f} s\n"
                )
                sys.stderr.flush()

        return lines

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


class OutputError(OSError):
    """The results folder cannot be written; raised before the run (:func:`prepare_output`)."""


#: Every file a run writes into its results folder; a rerun into the same folder removes
#: those it does not rewrite (nothing else is ever deleted).
RESULT_FILES = (
    "metrics.json",
    "flow.csv",
    "flow.png",
    "trajectories.csv",
    "paths.json",
    "trajectories.png",
    "run.gif",
    "view.html",
    "view_data.json",
)
#: Written last, once every result file is in place: the folder holds one complete run.
MARKER = "run_complete.json"
_STAGE_PREFIX = ".partial-"

#: Units of ``metrics.json``'s fields (also in docs/guide.md, "What a run writes").
UNITS = {
    "simulated_s, makespan, travel_times, time_present, robot_status.arrival_time": "s",
    "robot_status.remaining_m": "m (path length left)",
    "robot_status.remaining_s": "s (at v_target)",
    "reasons": "robots (why not arrived; queued/not_due: never spawned)",
    "wall_time_s": "s (wall clock)",
    "*_events": "(time s, robot ids...)",
    "path_lengths, ppd_rmse*": "m",
    "ppd_magics*, ppd_sqrt_mean_segment*": "sqrt(m): root of a mean distance in m",
    "max_speed, robot_status.max_speed": "m/s",
    "gap_max, gaps": "m (positions)",
    "gap_velocity_max, gaps_velocity": "m/s",
    "sample_period": "s",
    "guard.margin_m": "m",
    "config": "as in the scenario file, by section (units in docs/scenarios.md)",
}


def prepare_output(out: str | Path) -> Path:
    """Create the results folder ``out`` if needed and check it is writable (before a run).

    Leftover staging folders of an earlier, killed run (``.partial-*``) are removed.

    Raises:
        OutputError: ``out`` is an existing file, or cannot be created or written.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"results folder {out}: is an existing file; expected a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(
            f"results folder {out}: cannot be created ({exc.strerror or exc})"
        ) from None
    try:
        fd, probe = tempfile.mkstemp(dir=out, prefix=".write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"results folder {out}: not writable ({exc.strerror or exc})") from None
    for old in out.glob(f"{_STAGE_PREFIX}*"):
        if old.is_dir():
            shutil.rmtree(old, ignore_errors=True)
    return out


def run_scenario(
    scenario: Scenario,
    out: str | Path | None = None,
    *,
    solver: str | None = None,
    steps: int | None = None,
    record_gap: bool | None = None,
    progress: bool = True,
    plots: bool = True,
    gif: bool = True,
    planner: dict[str, Any] | None = None,
    keep_interrupted: bool = False,
    simulator: SimulatorFactory | None = None,
) -> dict[str, Any]:
    """Run ``scenario``; write results into ``out`` (if given); return the metrics dict.

    ``solver``, ``record_gap`` (None: the scenario's) and ``planner``
    (:class:`PlannerConfig` fields) override the scenario's values; ``metrics["config"]``
    holds the values the run used. ``steps``: at most this many timesteps (the duration
    still applies). ``out`` is checked for writability before the run
    (:class:`OutputError`). ``keep_interrupted`` (the CLI): a Ctrl-C during the run stops it
    and the results so far are written with ``outcome = "interrupted"``; otherwise the
    ``KeyboardInterrupt`` propagates. ``simulator``: what the robots run on (see
    :func:`build_world`).
    """
    if out is not None:
        prepare_output(out)
    t0 = time.perf_counter()
    runner = ScenarioRunner(
        scenario, solver, record_gap, simulator=simulator, **(planner or {})
    )
    scenario = runner.scenario
    rec = runner.run(steps, progress_bar(progress, f"{scenario.name} "), keep_interrupted)
    wall = time.perf_counter() - t0
    status = robot_status(runner)
    metrics = _run_metrics(runner, rec, status, wall)
    flow = flow_of(runner)
    metrics["flow"] = flow.summary()
    metrics.update(runner.sim.result_metrics())
    metrics["summary"] = run_summary(metrics)
    if out is not None:
        write_results(
            Path(out), scenario, rec, metrics, plots=plots, gif=gif, progress=progress, flow=flow
        )
    return metrics


def _run_metrics(
    runner: ScenarioRunner, rec: RunRecord, status: list[dict[str, Any]], wall: float
) -> dict[str, Any]:
    """The metrics dict of a finished run (see :func:`run_scenario`): outcome, counts,
    guard, per-robot status, the config and the trajectory metrics."""
    scenario = runner.scenario
    arrivals = [x["arrival_time"] if x["arrived"] else None for x in status]
    m = compute_run_metrics(
        rec.positions, rec.radii, rec.times, scenario.map, rec.paths, arrival_times=arrivals
    )
    config = planner_config(scenario)
    warned = stall_warnings(rec, [x["arrived"] for x in status], config)
    for x, w in zip(status, warned, strict=True):
        x["warnings"] = w
    for x, why in zip(status, not_arrived_reasons(rec, status, config), strict=True):
        x.update(why)
    guard = runner.sim.guard
    n_arrived = sum(x["arrived"] for x in status)
    reasons = dict.fromkeys(REASONS, 0)
    for x in status:
        if x["reason"] is not None:
            reasons[x["reason"]] += 1
    now = runner.sim.time + 1e-9
    reasons["not_due"] = sum(p.due > now for p in runner.pending)
    reasons["queued"] = len(runner.pending) - reasons["not_due"]
    metrics = {
        "scenario": scenario.name,
        "source": scenario.source,
        "mode": scenario.mode,
        "planner": scenario.planner,
        "solver": scenario.solver,
        "seed": scenario.seed,
        "robots": len(rec.paths),
        "robots_scheduled": scenario.robots.count,
        "robots_arrived": n_arrived,
        "robots_not_arrived": len(status) - n_arrived,
        "robots_not_spawned": len(runner.pending),
        "robots_deadlocked": sum("deadlocked" in x["warnings"] for x in status),
        "robots_driven_backwards": sum("driven_backwards" in x["warnings"] for x in status),
        "reasons": reasons,
        "all_arrived": bool(not runner.pending and n_arrived == len(status)),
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
        "config": scenario.to_dict(),
        **({"orca": dataclasses.asdict(runner.config)} if scenario.mode == "orca" else {}),
        **m.to_dict(),
        "gap_max": max(rec.gaps) if rec.gaps else None,
        "gaps": rec.gaps or None,
        "gap_velocity_max": max(rec.gaps_velocity) if rec.gaps_velocity else None,
        "gaps_velocity": rec.gaps_velocity or None,
        "units": UNITS,
    }
    return metrics


def run_summary(m: dict[str, Any]) -> str:
    """One line saying how a run ended (printed at the end of every CLI run)."""
    n, a = m["robots"], m["robots_arrived"]
    parts = [f"{a} of {n} robot{'s' if n != 1 else ''} arrived"]
    reasons = m.get("reasons") or {}
    if m["robots_not_arrived"]:
        why = [
            f"{reasons[k]} {k.replace('_', ' ')}"
            for k in REASONS
            if reasons.get(k)
        ]
        if not reasons:  # metrics of a run before per-robot reasons
            why = [
                f"{m[k]} {label}"
                for k, label in (
                    ("robots_deadlocked", "deadlocked"),
                    ("robots_driven_backwards", "driven backwards"),
                )
                if m.get(k)
            ]
        parts.append(
            f"{m['robots_not_arrived']} did not" + (f" ({', '.join(why)})" if why else "")
        )
    elif m.get("robots_driven_backwards"):
        parts.append(f"{m['robots_driven_backwards']} driven backwards on the way")
    if m["robots_not_spawned"]:
        waiting = [
            f"{reasons[k]} {label}"
            for k, label in (("queued", "queued"), ("not_due", "not yet due"))
            if reasons.get(k)
        ]
        parts.append(
            f"{m['robots_not_spawned']} never spawned"
            + (f" ({', '.join(waiting)})" if waiting else "")
        )
    if m["robots_flagged"]:
        parts.append(f"{m['robots_flagged']} flagged by the guard")
    head = {
        "completed": "ran",
        "diverged": "DIVERGED",
        "interrupted": "INTERRUPTED",
    }.get(m["outcome"], m["outcome"])
    text = (
        f"{m['scenario']}: {head}, {m['steps']} steps ({m['simulated_s']:g} s simulated, "
        f"{m['wall_time_s']:.0f} s wall); " + ", ".join(parts)
    )
    block = m.get("runtime")
    if block and block.get("flagged"):
        text += "; FLAGGED by the runtime: " + ", ".join(block["flags"])
    return text


def robot_status(runner: ScenarioRunner) -> list[dict[str, Any]]:
    """Per robot (in id order, the order of ``RunRecord``'s columns): whether and when it
    arrived (s; None if it did not), its largest speed (m/s) and the guard's flags (plus
    ``"not_arrived"``). :func:`run_scenario`'s metrics add ``warnings``
    (:func:`stall_warnings`) and ``reason``, ``remaining_m``, ``remaining_s``
    (:func:`not_arrived_reasons`)."""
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
                "arrival_time": r.arrived_at if arrived else None,
                "max_speed": sim.guard.max_speed.get(rid),
                "flags": flags,
            }
        )
    return out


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
    status: list[dict[str, Any]],
    config: PlannerConfig,
    window: float = 10.0,
) -> list[dict[str, Any]]:
    """Per robot (``status`` as :func:`robot_status` gives it, with its ``warnings`` from
    :func:`stall_warnings`): ``reason`` why it did not arrive (None if it did),
    ``remaining_m``, its remaining path length (m, from the closest point of its global
    path to its last position on to the goal; None if it arrived), and ``remaining_s``, the
    time it would need for that at ``v_target`` (s).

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
        if x["arrived"]:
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
            remaining = max(0.0, length - min(max(s, 0.0), length))
        flags, warnings = set(x.get("flags", ())), set(x.get("warnings", ()))
        reason = next((f for f in REASONS[:5] if f in flags | warnings), None)
        if reason is None and remaining is not None and last is not None:
            t_last = times[present[-1]]
            k0 = present[np.searchsorted(times[present], t_last - window - 1e-9)]
            left = float(np.linalg.norm(goal - last))
            if t_last - times[present[0]] < window - 1e-9:
                reason = "en_route"
            elif np.linalg.norm(goal - pos[k0, i]) - left >= 0.05 * config.robots.v_target * window:
                reason = "en_route"
            elif left <= config.tolerance + 2 * config.planning.safety_multiplier * float(rec.radii[i]):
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
    from gbp_gtsam.scenarios.world import point_segment_distance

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
                near = np.linalg.norm(d) < 1.5 * config.planning.safety_multiplier * (radii[i] + radii[j])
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


def write_results(
    out: Path,
    scenario: Scenario,
    rec: RunRecord,
    metrics: dict,
    plots: bool,
    gif: bool,
    progress: bool = False,
    flow: Flow | None = None,
) -> list[str]:
    """``metrics.json``, ``trajectories.csv``, ``paths.json``, PNG, GIF and viewer into ``out``
    (and ``flow.csv``/``flow.png`` of ``flow``, if given).

    Everything is written into a staging folder inside ``out`` first, then renamed into
    place; result files of an earlier run that are not rewritten are removed; the marker
    :data:`MARKER` is written last. Returns the names of the files written.
    """
    out = prepare_output(out)
    (out / MARKER).unlink(missing_ok=True)  # from here on the folder is not complete
    stage = Path(tempfile.mkdtemp(dir=out, prefix=_STAGE_PREFIX))
    try:
        _write_files(stage, scenario, rec, metrics, plots, gif, progress)
        if flow is not None:
            write_flow(stage, flow, plot=plots, title=scenario.name)
        written = sorted(p.name for p in stage.iterdir() if p.is_file())
        for name in RESULT_FILES:
            if name not in written:
                (out / name).unlink(missing_ok=True)
        for name in written:
            os.replace(stage / name, out / name)
        atomic_text(
            out / MARKER,
            json.dumps(
                {
                    "scenario": scenario.name,
                    "outcome": metrics["outcome"],
                    "summary": metrics.get("summary"),
                    "files": written,
                    "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                },
                indent=1,
            ),
        )
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return written


def atomic_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file beside it, replaced atomically."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _write_files(
    out: Path,
    scenario: Scenario,
    rec: RunRecord,
    metrics: dict,
    plots: bool,
    gif: bool,
    progress: bool,
) -> None:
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
            "spawned_at": _round(float(rec.spawn_times[j])),
            "path": np.asarray(rec.paths[j]).tolist(),
        }
        for j in range(len(rec.paths))
    ]
    (out / "paths.json").write_text(json.dumps(paths, indent=1))
    if plots:
        from gbp_gtsam import viz

        viz.plot_run(
            scenario.map,
            rec,
            out / "trajectories.png",
            title=_title(scenario, metrics),
            status=metrics.get("robot_status"),
        )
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
    n = metrics["robots"]
    ended = f"{metrics['robots_arrived']}/{n} arrived"
    if metrics.get("robots_not_spawned"):
        ended += f", {metrics['robots_not_spawned']} not spawned"
    if metrics.get("robots_flagged"):
        ended += f", {metrics['robots_flagged']} flagged"
    if metrics.get("outcome", "completed") != "completed":
        ended += f" ({metrics['outcome']})"
    ppd = metrics["ppd_rmse"]
    return (
        f"{scenario.name}: {scenario.mode.upper()}, {scenario.planner}, "
        f"{n} robot{'s' if n != 1 else ''}; {ended}\n"
        f"collisions {metrics['inter_robot_collisions']} inter-robot, "
        f"{metrics['environment_collisions']} env; "
        f"PPD RMSE {'n/a' if ppd is None else f'{ppd:.2f} m'}; "
        f"t = {metrics['simulated_s']:g} s"
    )


def _round(x: float) -> float:
    """``x`` to 9 significant digits (no float noise like 20.799999999999997 in outputs)."""
    return float(f"{x:.9g}")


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
    if isinstance(x, float):
        return _round(x) if math.isfinite(x) else None
    return x
