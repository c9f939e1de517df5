"""Command line: ``gbp-gtsam run SCENARIO [options]`` (also ``python -m gbp_gtsam``).

SCENARIO is a shipped scenario (``gbp-gtsam list``) or the path to a scenario TOML file.
``gbp-gtsam experiment NAME`` runs (or resumes) one of the paper's experiments
(``table1``, ``comms-failure``, ``distributed-vs-centralised``; docs/reproducing.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

#: Exit code of a run in which the guard flagged robots or GBP diverged.
EXIT_FLAGGED = 4


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gbp-gtsam", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list the shipped scenarios")
    run = sub.add_parser("run", help="run a scenario and write its results")
    run.add_argument("scenario", help="shipped scenario name or path to a .toml file")
    run.add_argument("--mode", choices=["wt", "pt", "local"], help="how global paths are followed")
    run.add_argument("--planner", choices=["rrtstar", "sp", "straight"], help="global planner")
    run.add_argument("--robots", type=int, help="number of robots")
    run.add_argument("--seed", type=int, help="random seed")
    run.add_argument("--comms-failure", type=float, help="probability a radio is off (0..1)")
    run.add_argument("--gamma", type=float, dest="comms_failure", help=argparse.SUPPRESS)
    run.add_argument(
        "--solver",
        choices=["gbp", "lm"],
        default="gbp",
        help="distributed GBP, or the centralised LM reference in the loop",
    )
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override any scenario value, validated like the file: e.g. "
        "--set planning.damping=0.5 --set robots.radius=2 --set duration=30 "
        "(VALUE is read as TOML: numbers, true/false, quoted or bare strings)",
    )
    run.add_argument(
        "--preset",
        choices=["paper", "magics", "gbpplanner"],
        help="the planner loop of a reference implementation (applied before --set); "
        "see docs/reproducing.md",
    )
    run.add_argument("--duration", type=float, help="simulated seconds")
    run.add_argument("--steps", type=int, help="at most this many timesteps")
    run.add_argument(
        "--record-gap",
        action="store_true",
        help="record per timestep the gap to the joint LM optimum",
    )
    run.add_argument("--out", default=None, help="results folder (default: runs/SCENARIO)")
    run.add_argument("--no-progress", action="store_true")
    run.add_argument("--no-gif", action="store_true")
    run.add_argument(
        "--accept-flagged",
        action="store_true",
        help="exit 0 even if the guard flagged robots (non-physical speed, off the map, "
        "non-finite state); default: exit code 4",
    )
    from gbp_gtsam.runtime.scenario import add_arguments as _runtime_arguments

    _runtime_arguments(run)
    view = sub.add_parser(
        "view",
        help="write a results folder's view.html (browser replay) and open it",
        description="Write DIR/view.html (a self-contained replay of the run) from "
        "DIR/view_data.json, or from DIR's trajectories when a run predates it; open it.",
    )
    view.add_argument("folder", help="a results folder (what `gbp-gtsam run --out` wrote)")
    view.add_argument("--no-open", action="store_true", help="write the page, do not open it")
    from gbp_gtsam.experiments import EXPERIMENTS

    exp = sub.add_parser(
        "experiment",
        help="run or resume one of the paper's experiments (a resumable sweep)",
        description="Run or resume an experiment: a sweep of cases whose results are kept in "
        "--out (running again skips finished cases), then its CSV/Markdown/PNG report.",
    )
    exp.add_argument("name", choices=sorted(EXPERIMENTS), help="which experiment")
    exp.add_argument("--out", default=None, help="results folder (default: runs/experiments/NAME)")
    exp.add_argument("--seeds", type=int, help="runs (seeds) per setting")
    exp.add_argument("--robots", type=int, help="robots per (collaborative) run")
    exp.add_argument(
        "--executor",
        choices=["process", "serial", "dask"],
        default="process",
        help="worker processes on this machine, this process, or a Dask cluster",
    )
    exp.add_argument("--scheduler", help="dask scheduler address (default: a LocalCluster)")
    exp.add_argument("--workers", type=int, help="worker processes (default: the CPU count)")
    exp.add_argument("--full", action="store_true", help="the paper's sizes (seeds, robots); hours")
    exp.add_argument("--no-progress", action="store_true")
    return parser


def _experiment(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from pathlib import Path

    from gbp_gtsam.experiments import run_experiment

    for key in ("seeds", "robots", "workers"):
        value = getattr(args, key)
        if value is not None and value < 1:
            parser.error(f"--{key} must be >= 1, got {value}")
    out = Path(args.out) if args.out else Path("runs") / "experiments" / args.name
    rep = run_experiment(
        args.name,
        out,
        seeds=args.seeds,
        robots=args.robots,
        full=args.full,
        executor=args.executor,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.no_progress,
    )
    print(rep["text"])
    total = len(rep["records"])
    failed, flagged = rep["failed"], rep["flagged"]
    print(
        f"{rep['ran']} of {total} cases ran ({total - rep['ran']} resumed), {failed} failed, "
        f"{flagged} flagged; results in {out}/: "
        + ", ".join(sorted(p.name for p in rep["paths"].values())),
        file=sys.stderr,
    )
    return 1 if failed else (EXIT_FLAGGED if flagged else 0)


def _overrides(items: Sequence[str]) -> dict:
    """``--set section.key=value`` items as :meth:`Scenario.replace` keywords."""
    import tomllib

    from gbp_gtsam.scenarios.config import ScenarioError

    out: dict = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ScenarioError(f"--set {item!r}: expected SECTION.KEY=VALUE")
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()  # a bare word: a string
        section, dot, name = key.partition(".")
        if dot and section not in ("robots", "planning"):
            raise ScenarioError(
                f"--set {key}: unknown section {section!r}; expected robots.KEY, planning.KEY "
                "or a top-level key (mode, planner, seed, duration, ...)"
            )
        out[f"{section}__{name}" if dot else key] = value
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    parser = _parser()
    args = parser.parse_args(argv)
    from gbp_gtsam.scenarios.config import ScenarioError, load_scenario, shipped_scenarios

    if args.command == "list":
        for name in shipped_scenarios():
            s = load_scenario(name, check=False)
            print(f"{name:18s} {s.description}")
        return 0
    if args.command == "experiment":
        return _experiment(args, parser)
    if args.command == "view":
        from gbp_gtsam.viewer.command import view_folder

        try:
            view_folder(args.folder, open_browser=not args.no_open)
        except (FileNotFoundError, ValueError) as exc:
            print(f"gbp-gtsam: error: {exc}", file=sys.stderr)
            return 2
        return 0
    changes: dict = {}
    for key, target in (
        ("mode", "mode"),
        ("planner", "planner"),
        ("seed", "seed"),
        ("duration", "duration"),
        ("robots", "robots__count"),
        ("comms_failure", "planning__comms_failure"),
    ):
        value = getattr(args, key)
        if value is not None:
            changes[target] = value
    try:
        if args.preset:
            from gbp_gtsam.scenarios.presets import preset_changes

            changes.update(preset_changes(args.preset))
        changes.update(_overrides(args.set))
        scenario = load_scenario(args.scenario)
        if changes:
            scenario = scenario.replace(**changes)
    except ScenarioError as exc:
        print(f"gbp-gtsam: error: {exc}", file=sys.stderr)
        return 2
    if args.steps is not None and args.steps < 1:
        parser.error(f"--steps must be >= 1, got {args.steps}")
    from pathlib import Path

    from gbp_gtsam.scenarios.run import run_scenario

    if args.runtime != "in-process":  # robots as nodes (docs/runtime.md)
        from gbp_gtsam.runtime.scenario import runner_for

        run_scenario = runner_for(args)
    out = Path(args.out) if args.out else Path("runs") / scenario.name
    m = run_scenario(
        scenario,
        out,
        solver=args.solver,
        steps=args.steps,
        record_gap=args.record_gap,
        progress=not args.no_progress,
        gif=not args.no_gif,
    )
    keys = (
        "scenario",
        "mode",
        "planner",
        "robots",
        "robots_arrived",
        "steps",
        "inter_robot_collisions",
        "environment_collisions",
        "ppd_rmse",
        "ppd_magics",
        "makespan",
        "gap_max",
    )
    print(json.dumps({k: m.get(k) for k in keys}, default=float))
    print(f"results in {out}/", file=sys.stderr)
    if m["outcome"] == "diverged" or m["robots_flagged"]:
        print(
            f"gbp-gtsam: {m['robots_flagged']} robot(s) flagged by the guard "
            f"({', '.join(f'{n} {k}' for k, n in m['flags'].items() if n)})"
            + (f"; the run stopped: {m['error']}" if m["outcome"] == "diverged" else ""),
            file=sys.stderr,
        )
        if not args.accept_flagged:
            return EXIT_FLAGGED
    return 0
