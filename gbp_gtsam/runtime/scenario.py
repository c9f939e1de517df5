"""Scenario runs on the networked runtime: ``gbp-gtsam run SCENARIO --runtime zenoh``.

The run is the in-process one (:func:`gbp_gtsam.app.run_scenario`: spawns,
metrics, trajectories, plots, viewer) with its Simulator replaced by a
:class:`~gbp_gtsam.runtime.network.NetworkedSimulator` (or, ``runtime="per-robot"``,
the in-memory :class:`~gbp_gtsam.runtime.local.PerRobotSimulator`). The results folder
also gets ``runtime.json``: the per-robot message counters and the timing, and
``metrics.json`` a ``runtime`` block (:func:`~gbp_gtsam.runtime.accounting.runtime_block`:
exact or deadline mode, the block counts, round timeouts, flags). A run the runtime could
not answer exactly stops with ``outcome = "failed"`` and the error in ``metrics.json``'s
``error``.

The runtime's simulator reaches the run through ``run_scenario``'s ``simulator`` factory
(:func:`gbp_gtsam.scenarios.runs.runner.build_team`).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gbp_gtsam.runtime.accounting import runtime_block
from gbp_gtsam.runtime.options import Faults, RuntimeOptions

if TYPE_CHECKING:
    from gbp_gtsam.factors import DistanceField
    from gbp_gtsam.scenarios.config.scenario import Scenario
    from gbp_gtsam.scenarios.planning.config import PlannerConfig
    from gbp_gtsam.scenarios.runs.report import RunReport

RUNTIMES = ("in-process", "zenoh", "per-robot")

__all__ = ["RUNTIMES", "add_arguments", "run_scenario_on", "runner_for", "runtime_block"]


def run_scenario_on(
    runtime: str,
    scenario: Scenario,
    out: str | Path | None = None,
    *,
    options: RuntimeOptions | None = None,
    **kwargs: Any,
) -> RunReport:
    """:func:`gbp_gtsam.app.run_scenario` (the run with its pictures) with the robots on
    ``runtime`` ("zenoh" or "per-robot"); returns its report. ``kwargs``: that function's."""
    from gbp_gtsam import app
    from gbp_gtsam.runtime.local import per_robot_simulator
    from gbp_gtsam.runtime.network import networked_simulator
    from gbp_gtsam.scenarios.simulation.simulator import Simulator

    if runtime not in RUNTIMES[1:]:
        raise ValueError(f"runtime must be one of {', '.join(RUNTIMES[1:])}, got {runtime!r}")
    made: list[Simulator] = []
    capacity = scenario.robots.count

    def factory(
        config: PlannerConfig,
        field: DistanceField | None = None,
        bounds: tuple[float, float, float, float] | None = None,
    ) -> Simulator:
        if runtime == "zenoh":
            sim = networked_simulator(
                config, field, bounds=bounds, capacity=capacity, options=options
            )
        else:
            sim = per_robot_simulator(config, field, bounds=bounds)
        made.append(sim)
        return sim

    t0 = time.perf_counter()
    try:  # the simulator adds its outcome and runtime block (Team.result_metrics: its solver's)
        report = app.run_scenario(scenario, out, simulator=factory, **kwargs)
        timing = _report(runtime, made, time.perf_counter() - t0)
    finally:
        for sim in made:
            if hasattr(sim, "close"):
                sim.close()
    if out is not None:
        Path(out, "runtime.json").write_text(json.dumps(timing, indent=1))
    return report


def _report(runtime: str, sims: Sequence[Any], wall: float) -> dict[str, Any]:
    out: dict[str, Any] = {"runtime": runtime, "wall_s": wall}
    for sim in sims:
        solver = sim.solver
        rt = getattr(solver, "runtime", None)
        if rt is None:
            continue
        s = rt.stats()
        secs = np.asarray(solver.step_seconds)
        out.update(
            {
                "nodes_per_process": rt.opt.nodes_per_process,
                "workers": rt.n_workers,
                "endpoint": rt.endpoint,
                "timesteps": int(secs.size),
                "ms_per_timestep": float(secs.mean() * 1e3) if secs.size else None,
                "expected_blocks": int(solver.expected_blocks),
                "counters": {str(k): v for k, v in sorted(s["robots"].items())},
                "dropped": {"workers": s["workers"], "coordinator": s["coordinator"]},
                "restarts": s["restarts"],
                "block": runtime_block(rt.opt, s, solver.expected_blocks, solver.failure),
            }
        )
    return out


# -- CLI ------------------------------------------------------------------------------------
def add_arguments(run: argparse.ArgumentParser) -> None:
    """The ``run`` subcommand's runtime options."""
    run.add_argument(
        "--runtime",
        choices=RUNTIMES,
        default="in-process",
        help="where the robots plan: all in this process (batched engine), one node per "
        "robot over Zenoh, or per-robot nodes in memory (docs/runtime.md)",
    )
    run.add_argument("--nodes-per-process", type=int, default=8, metavar="K",
                     help="--runtime zenoh: robot nodes per worker process")
    run.add_argument("--listen", default="tcp/127.0.0.1:0", metavar="ENDPOINT",
                     help="--runtime zenoh: the coordinator's Zenoh endpoint")
    run.add_argument("--worker-listen", default="tcp/127.0.0.1:0", metavar="ENDPOINT",
                     help="--runtime zenoh: each launched worker's own endpoint")
    run.add_argument("--no-launch", action="store_true",
                     help="--runtime zenoh: start no workers here; they join from other "
                     "machines (the commands are printed)")
    run.add_argument("--faults", default=None, metavar="JSON",
                     help='--runtime zenoh: injected faults, e.g. \'{"loss": 0.1}\'')
    run.add_argument("--round-timeout", type=float, default=None, metavar="S",
                     help="--runtime zenoh: deadline mode, a robot's external pass goes on "
                     "after S s with stale copies of missing blocks (default: exact "
                     "timesteps without --faults, 0.5 s with; docs/runtime.md)")


def runner_for(args: argparse.Namespace) -> Callable[..., RunReport]:
    """A ``run_scenario``-like callable for the parsed ``run`` arguments."""
    if args.nodes_per_process < 1:
        raise SystemExit(f"gbp-gtsam: error: --nodes-per-process must be >= 1, got "
                         f"{args.nodes_per_process}")
    try:
        faults = Faults.from_json(args.faults) if args.faults else Faults()
    except (ValueError, TypeError) as exc:  # (JSONDecodeError is a ValueError)
        raise SystemExit(
            f"gbp-gtsam: error: --faults {args.faults!r}: {exc} (expected a JSON object of "
            "loss, delay, jitter, reorder, reorder_delay, links, seed)"
        ) from None
    round_timeout = args.round_timeout
    if round_timeout is None and faults.any:
        round_timeout = 0.5  # lossy links: a deadline, late blocks counted
    try:
        options = RuntimeOptions(
            nodes_per_process=args.nodes_per_process, listen=args.listen, faults=faults,
            worker_listen=args.worker_listen, launch=not args.no_launch,
            round_timeout=round_timeout,  # None: exact synchronous timesteps
        )
    except ValueError as exc:
        raise SystemExit(f"gbp-gtsam: error: {exc}") from None

    def run(scenario: Scenario, out: str | Path | None = None, **kwargs: Any) -> RunReport:
        return run_scenario_on(args.runtime, scenario, out, options=options, **kwargs)

    return run
