"""Running a :class:`~gbp_gtsam.scenarios.config.scenario.Scenario`: spawn, plan, simulate, measure.

``run_scenario(scenario, out)`` builds the map's distance field, the global planner and
the distributed planner (:class:`~gbp_gtsam.scenarios.simulation.simulator.Simulator`), spawns the
robots as the scenario's layout says (all at once, or at ``spawn_rate`` per second with
a queue while a spawn point is occupied; :mod:`.spawning`), runs for ``duration`` seconds or
until every robot has arrived, and reports the run (:mod:`.report`, :mod:`.diagnosis`) and,
given a folder, writes its results there (:mod:`.results`).

:class:`ScenarioRunner` is one run: :meth:`~ScenarioRunner.start`,
:meth:`~ScenarioRunner.step` timestep by timestep (or :meth:`~ScenarioRunner.run`), then its
:meth:`~ScenarioRunner.record` (:class:`~gbp_gtsam.scenarios.runs.record.RunRecord`) and its
:attr:`~ScenarioRunner.spawns` (:class:`~gbp_gtsam.scenarios.runs.spawning.SpawnLog`).
"""

from __future__ import annotations

import contextlib
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gbp_gtsam.factors import DistanceField
from gbp_gtsam.scenarios.config.params import section_of
from gbp_gtsam.scenarios.config.scenario import Scenario
from gbp_gtsam.scenarios.planning.config import PlannerConfig
from gbp_gtsam.scenarios.runs.flow import flow_of
from gbp_gtsam.scenarios.runs.progress import progress_bar
from gbp_gtsam.scenarios.runs.record import RunRecord, record_of
from gbp_gtsam.scenarios.runs.report import RunReport, run_report
from gbp_gtsam.scenarios.runs.results import ArtifactWriter, output_folder, write_results
from gbp_gtsam.scenarios.runs.spawning import PendingSpawn, SpawnLog, spawn_pass, spawn_schedule
from gbp_gtsam.scenarios.simulation.guard import RunDivergedError
from gbp_gtsam.scenarios.simulation.simulator import Simulator
from gbp_gtsam.scenarios.simulation.team import Team
from gbp_gtsam.scenarios.world import offset_path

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


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal asking the process to end (SIGTERM, SIGHUP), handled as a
    Ctrl-C is (:func:`signals_interrupt`); ``signal``: its name."""

    def __init__(self, signum: int) -> None:
        self.signal = signal.Signals(signum).name
        super().__init__(self.signal)


#: The signals :func:`signals_interrupt` turns into :class:`Interrupted`
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


@contextlib.contextmanager
def signals_interrupt() -> Iterator[None]:
    """Within the block SIGTERM and SIGHUP (what ``timeout``, systemd, docker, batch
    schedulers and a closed terminal send) raise :class:`Interrupted`, a
    ``KeyboardInterrupt``, as SIGINT (Ctrl-C) raises one: a run with ``keep_interrupted``
    saves its whole timesteps so far. The handlers before are restored after the block
    (outside the main thread, where Python cannot handle signals, nothing changes)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        raise Interrupted(signum)

    before = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in before.items():
            signal.signal(s, h)


def interrupt_cause(exc: KeyboardInterrupt) -> str:
    """What stopped a run: the signal's name, or ``Ctrl-C``."""
    return exc.signal if isinstance(exc, Interrupted) else "Ctrl-C"


#: ``factory(config, field, bounds=...)`` → a :class:`Simulator` (or subclass) for a GBP run
SimulatorFactory = Callable[..., Simulator]


def build_team(
    scenario: Scenario, simulator: SimulatorFactory | None = None
) -> tuple[Any, DistanceField | None, Team]:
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

        orca = orca_config(scenario)
        return orca, None, OrcaSimulator(orca, world)
    config = planner_config(scenario)
    field = (
        world.distance_field(scenario.map_spec.resolution) if scenario.has_obstacles() else None
    )
    factory: SimulatorFactory = Simulator if simulator is None else simulator
    sim = factory(config, field, bounds=tuple(world.bounds))
    if config.robots.arrive_rule == "exit_line":  # robots leave across their exit's section
        sim.set_exits(world.exit_lines())
    return config, field, sim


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
        the robots run on (see :func:`build_team`; default the batched GBP
        :class:`Simulator`)."""
        if solver is not None:
            planner["solver"] = solver
        if record_gap is not None:
            planner["record_gap"] = record_gap
        scenario = with_planner(scenario, **planner)
        self.scenario = scenario
        self.rng = np.random.default_rng(scenario.seed)
        self.config, self.field, self.sim = build_team(scenario, simulator)
        #: how the run ended: "completed" (duration or every robot arrived) or
        #: "diverged" (GBP's means went non-finite: the run stopped there)
        self.outcome = "completed"
        self.error: str | None = None
        self.planner = None
        if scenario.mode != "local" and scenario.planner != "straight":
            self.planner = scenario.global_planner()
        #: the spawn schedule, the queue and who spawned when (:mod:`.spawning`)
        self.spawns = SpawnLog(spawn_schedule(scenario, self.rng))

    # -- spawning -----------------------------------------------------------------------
    @property
    def pending(self) -> list[PendingSpawn]:
        """The robots not spawned yet, in due order (``spawns.pending``)."""
        return self.spawns.pending

    @property
    def paths(self) -> dict[int, Array]:
        """By robot id, the global path of every robot spawned so far."""
        return {rid: s.path for rid, s in self.spawns.spawned.items()}

    @property
    def meta(self) -> dict[int, dict[str, Any]]:
        """By robot id, ``start``, ``goal``, ``due`` and ``spawned_at`` of every robot
        spawned so far (``spawns.spawned`` as dicts)."""
        return {rid: s.as_dict() for rid, s in self.spawns.spawned.items()}

    @property
    def queue_log(self) -> list[tuple[float, int]]:
        """Per spawn pass ``(t s, robots due but still waiting for a free start)``."""
        return self.spawns.queue

    def spawn_due(self) -> None:
        """Spawn every pending robot that is due and whose start is free (queue order; the
        rule: :func:`~gbp_gtsam.scenarios.runs.spawning.spawn_pass`). The number still
        waiting after the pass is appended to :attr:`queue_log`."""
        spawn_pass(self.sim, self.spawns, self.scenario.robots.radius, self.route)

    def route(self, p: PendingSpawn) -> Array | None:
        """The global path of ``p`` (None in local mode without a planner). A robot placed
        across its lane (``robots.lane_spread``) follows the lane route offset by its place
        with the structured planner; other planners plan from its start to its goal."""
        if self.planner is None:
            return None if self.scenario.mode == "local" else np.stack([p.start, p.goal])
        world = self.scenario.map
        clearance = self.scenario.planning_clearance()  # the radius (+ RRT*'s margin)
        if p.lane_start is None or self.scenario.planner != "sp":
            planned: Array = self.planner.plan(p.start, p.goal, world, self.rng, clearance)
            return planned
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
    ) -> RunRecord:
        """Run until the scenario's duration, every robot has arrived, or ``steps`` timesteps
        (a cap: at most ``min(steps, ceil(duration / dt))``).

        ``keep_interrupted``: a ``KeyboardInterrupt`` (Ctrl-C, or SIGTERM/SIGHUP within
        :func:`signals_interrupt`) stops the run, what was simulated up to the last
        complete timestep is kept and :attr:`outcome` is ``"interrupted"`` (default: the
        interrupt propagates, e.g. to a sweep).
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
        except KeyboardInterrupt as exc:
            if not keep_interrupted:
                raise
            # keep whole timesteps only: drop what the interrupted one had recorded
            del sim.trajectory[kept[0] :], sim.horizons[kept[1] :], sim.links[kept[2] :]
            t = sim.trajectory[-1][0] if sim.trajectory else 0.0
            self.outcome = "interrupted"
            self.error = (
                f"interrupted ({interrupt_cause(exc)}) after t = {t:g} s of "
                f"{self.scenario.duration:g} s"
            )
            if progress is not None:
                sys.stderr.write("\n")
        return self.record()

    def record(self) -> RunRecord:
        """The run so far as plain arrays."""
        return record_of(self.sim, self.spawns, self.scenario.robots.radius)


def run_scenario(
    scenario: Scenario,
    out: str | Path | None = None,
    *,
    solver: str | None = None,
    steps: int | None = None,
    record_gap: bool | None = None,
    progress: bool = True,
    planner: dict[str, Any] | None = None,
    keep_interrupted: bool = False,
    simulator: SimulatorFactory | None = None,
    artifacts: Sequence[ArtifactWriter] = (),
) -> RunReport:
    """Run ``scenario``; write results into ``out`` (if given); return its report.

    ``solver``, ``record_gap`` (None: the scenario's) and ``planner``
    (:class:`PlannerConfig` fields) override the scenario's values; ``report.config`` holds
    the values the run used. ``steps``: at most this many timesteps (the duration still
    applies). ``out`` is checked for writability before the run
    (:class:`OutputError`); if the run is refused or fails before anything is written, the
    folders made for it are removed again (:func:`~.results.output_folder`); a write
    that fails raises :class:`~.results.ResultsWriteError` after writing what it can.
    ``keep_interrupted`` (the CLI): a Ctrl-C during the run stops it
    and the results so far are written with ``outcome = "interrupted"``; otherwise the
    ``KeyboardInterrupt`` propagates. ``simulator``: what the robots run on (see
    :func:`build_team`). ``artifacts``: writers of the pictures in ``out`` beside the data
    (:func:`~gbp_gtsam.scenarios.runs.results.write_results`; :func:`gbp_gtsam.app.run_scenario`
    passes the plots and the viewer).
    """
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int | np.integer)
                              or steps < 1):
        raise ValueError(f"steps = {steps!r}: expected an integer >= 1 (None: the duration)")
    with output_folder(out) if out is not None else contextlib.nullcontext():
        t0 = time.perf_counter()
        runner = ScenarioRunner(
            scenario, solver, record_gap, simulator=simulator, **(planner or {})
        )
        scenario = runner.scenario
        rec = runner.run(steps, progress_bar(progress, f"{scenario.name} "), keep_interrupted)
        report = run_report(runner, rec, time.perf_counter() - t0)
        if out is not None:
            write_results(
                Path(out), scenario, rec, report, flow=flow_of(runner), artifacts=artifacts
            )
    return report
