"""Command line: gbp-gtsam run SCENARIO [options] (also python -m gbp_gtsam).

SCENARIO is a shipped scenario (gbp-gtsam list) or the path to a scenario TOML file.
gbp-gtsam experiment NAME runs (or resumes) one of the experiments
(table1, comms-failure, distributed-vs-centralised, junction-flow; docs/reproducing.md).
gbp-gtsam view DIR writes and opens a results folder's browser replay
(--png FILE: a picture of it instead, through headless Chromium).
gbp-gtsam list shows the shipped scenarios with their descriptions.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gbp_gtsam.scenarios.runs import RunReport

#: Exit codes (also in ``gbp-gtsam run --help`` and docs/guide.md).
EXIT_OK = 0  #: ran; every robot arrived
EXIT_ERROR = 1  #: an unexpected error (a bug: please report the traceback)
EXIT_BAD_INPUT = 2  #: bad input (scenario, option, results folder): nothing ran
EXIT_NOT_ARRIVED = 3  #: ran; some robots did not arrive (or never spawned)
EXIT_FLAGGED = 4  #: the guard flagged robots, or GBP diverged and the run stopped
EXIT_WRITE_FAILED = 5  #: ran, but not every result could be written (e.g. a full disk)
EXIT_INTERRUPTED = 130  #: interrupted (Ctrl-C, SIGTERM, SIGHUP); what was simulated is saved

EXIT_CODES = f"""exit codes:
  {EXIT_OK}    ran, every robot arrived
  {EXIT_BAD_INPUT}    bad input (scenario file, option value, results folder): nothing ran
  {EXIT_NOT_ARRIVED}    ran, some robots did not arrive or never spawned
  {EXIT_FLAGGED}    the guard flagged robots (non-physical speed, off the map, non-finite
       state) or GBP diverged and the run stopped (--accept-flagged: not an error);
       --runtime zenoh: the run failed (a robot could not answer exactly; always an
       error) or the runtime flagged it (metrics.json runtime.flags)
  {EXIT_WRITE_FAILED}    ran, but not every result could be written (a full disk, ...): the
       error names what failed, what was kept and where the rest went
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C, SIGTERM, SIGHUP): the whole timesteps so far are
       saved, outcome "interrupted"
  {EXIT_ERROR}    unexpected error"""


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("gbp_gtsam")
    except Exception:  # noqa: BLE001 - not installed as a distribution
        return "unknown"


class _Help(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults in the help (only where there is one), descriptions and epilogs as written."""

    def _get_help_string(self, action: argparse.Action) -> str:
        if action.default in (None, False, [], argparse.SUPPRESS):
            return action.help or ""
        return super()._get_help_string(action) or ""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gbp-gtsam", description=__doc__, formatter_class=_Help)
    parser.add_argument("--version", action="version", version=f"gbp-gtsam {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser(
        "list",
        help="list the shipped scenarios",
        description="The shipped scenarios: robot count, mode, planner, map, duration, file, "
        "and each one's description (indented under its row).",
        formatter_class=_Help,
    )
    _add_run(sub)
    _add_view_and_experiment(sub)
    return parser


def _choices(name: str) -> list[str]:
    """The accepted values of run key ``name``, from its declaration (``RunSpec``)."""
    from gbp_gtsam.scenarios.config.params import RunSpec

    return list(RunSpec.__dataclass_fields__[name].metadata["choices"])


def _add_run(sub: Any) -> None:
    """The ``run`` subcommand's options (choices read from the parameters' declarations)."""
    from gbp_gtsam.scenarios.config.presets import PRESETS

    run = sub.add_parser(
        "run",
        help="run a scenario and write its results",
        description="Run a scenario (a shipped name or a .toml file) and write its results "
        "folder: metrics.json, trajectories.csv, paths.json, trajectories.png, run.gif, "
        "view.html, and run_complete.json last. Options override the scenario's values.",
        epilog=EXIT_CODES,
        formatter_class=_Help,
    )
    run.add_argument("scenario", help="shipped scenario name or path to a .toml file")
    run.add_argument(
        "--mode", choices=_choices("mode"), help="how global paths are followed "
        "(waypoint tracking, path tracking, none, or the ORCA baseline without GBP); default: "
        "the scenario's"
    )
    run.add_argument(
        "--planner", choices=_choices("planner"),
        help="global planner; default: the scenario's",
    )
    run.add_argument("--robots", type=int, help="number of robots; default: the scenario's")
    run.add_argument("--seed", type=int, help="random seed; default: the scenario's")
    run.add_argument(
        "--comms-failure", type=float,
        help="probability a radio is off per timestep (0..1); default: the scenario's",
    )
    run.add_argument("--gamma", type=float, dest="comms_failure", help=argparse.SUPPRESS)
    run.add_argument(
        "--solver",
        choices=_choices("solver"),
        default=None,
        help="distributed GBP, or the centralised LM reference in the loop (default: the "
        "scenario's solver, gbp)",
    )
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override any scenario value, validated like the file: e.g. "
        "--set planning.damping=0.5 --set robots.radius=2 --set tracking.r_switch=5 "
        "--set map.resolution=0.5 --set duration=30 (sections: map, robots, planning, "
        "tracking; VALUE is read as TOML: numbers, true/false, quoted or bare strings)",
    )
    run.add_argument(
        "--preset",
        choices=list(PRESETS),
        help="the planner loop of a reference implementation (applied before --set); "
        "see docs/reproducing.md",
    )
    run.add_argument("--duration", type=float, help="simulated seconds; default: the scenario's")
    run.add_argument(
        "--import-path",
        action="append",
        default=[],
        metavar="DIR",
        help="put DIR on the Python path (first) before the scenario is read, so that "
        "[[planning.factors]] kind = \"module:Class\" can name a module of yours there; a "
        "scenario file never adds its own folder (docs/adding-a-factor.md)",
    )
    _add_run_outputs(run)
    from gbp_gtsam.runtime.scenario import add_arguments as _runtime_arguments

    _runtime_arguments(run)


def _add_run_outputs(run: Any) -> None:
    """The ``run`` subcommand's options of how long it runs and what it writes."""
    run.add_argument(
        "--steps",
        type=int,
        help="at most this many timesteps (a cap: the run still ends at the duration, or "
        "once every robot has arrived)",
    )
    run.add_argument(
        "--record-gap",
        action="store_true",
        help="record per timestep the gap to the joint LM optimum",
    )
    run.add_argument(
        "--out", default=None, help="results folder (default: runs/NAME, NAME the scenario's "
        "name, refused unless a plain folder name); checked for writability before the run; "
        "result files of an earlier run there are replaced"
    )
    run.add_argument(
        "--no-progress", action="store_true",
        help="no progress on stderr (default: a bar on a terminal, else a line per 10 %% or "
        "30 s)",
    )
    run.add_argument(
        "--no-gif", action="store_true", help="skip run.gif (the slowest output)"
    )
    run.add_argument(
        "--accept-flagged",
        action="store_true",
        help=f"do not fail (exit {EXIT_FLAGGED}) when the guard flagged robots (non-physical "
        "speed, off the map, non-finite state)",
    )


def _add_view_and_experiment(sub: Any) -> None:
    """The ``view`` and ``experiment`` subcommands' options."""
    view = sub.add_parser(
        "view",
        help="write a results folder's view.html (browser replay) and open it",
        description="Write DIR/view.html (a self-contained replay of the run) from "
        "DIR/view_data.json, or from DIR's trajectories when a run predates it; open it.",
        formatter_class=_Help,
    )
    view.add_argument("folder", help="a results folder (what gbp-gtsam run --out wrote)")
    view.add_argument("--no-open", action="store_true", help="write the page, do not open it")
    view.add_argument(
        "--png", metavar="FILE",
        help="instead of opening the page, write a picture of it at --time to FILE, through "
        "headless Chromium (docs/viewer.md)",
    )
    view.add_argument(
        "--time", type=float, metavar="T",
        help="with --png: the time shown, in s (default: the end of the run)",
    )
    from gbp_gtsam.scenarios.studies.experiments import EXPERIMENTS

    exp = sub.add_parser(
        "experiment",
        help="run or resume one of the paper's experiments (a resumable sweep)",
        description="Run or resume an experiment: a sweep of cases whose results are kept in "
        "--out (running again skips finished cases), then its CSV/Markdown/PNG report.",
        formatter_class=_Help,
    )
    exp.add_argument("name", choices=sorted(EXPERIMENTS), help="which experiment")
    exp.add_argument("--out", default=None, help="results folder (default: runs/experiments/NAME)")
    exp.add_argument("--seeds", type=int, help="runs (seeds) per setting")
    exp.add_argument("--robots", type=int, help="robots per (collaborative) run")
    exp.add_argument(
        "--duration",
        type=float,
        help="simulated seconds per run (table1, comms-failure; default: the experiment's, "
        "with --full the paper's)",
    )
    exp.add_argument(
        "--executor",
        choices=["process", "serial", "dask"],
        default="process",
        help="worker processes on this machine, this process, or a Dask cluster",
    )
    exp.add_argument(
        "--scheduler",
        help="address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (only with "
        "--executor dask; default: a LocalCluster on this machine); an address that does not "
        "answer within 5 s is an error",
    )
    exp.add_argument("--workers", type=int, help="worker processes (default: the CPU count)")
    exp.add_argument("--full", action="store_true", help="the paper's sizes (seeds, robots); hours")
    exp.add_argument(
        "--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
        help="a scenario setting for every run, as gbp-gtsam run's (repeatable), e.g. --set "
        "planning.horizon=2.5; not a key the experiment sweeps or sets (its axes, mode, "
        "duration, robots.count)",
    )
    exp.add_argument("--no-progress", action="store_true", help="no progress on stderr")


def _experiment(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from pathlib import Path

    from gbp_gtsam.scenarios.studies.experiments import run_experiment

    for key in ("seeds", "robots", "workers"):
        value = getattr(args, key)
        if value is not None and value < 1:
            parser.error(f"--{key} must be >= 1, got {value}")
    if args.scheduler is not None and args.executor != "dask":
        parser.error(f"--scheduler needs --executor dask (got --executor {args.executor})")
    from gbp_gtsam.scenarios.runs import OutputError, signals_interrupt

    out = Path(args.out) if args.out else Path("runs") / "experiments" / args.name
    from gbp_gtsam.scenarios.config.overrides import set_overrides

    try:
        settings = set_overrides(args.set)
        with signals_interrupt():  # SIGTERM/SIGHUP stop the sweep as Ctrl-C does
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
                duration=args.duration,
                settings=settings,
            )
    except (ValueError, OutputError, ConnectionError) as exc:  # a bad option, case setting,
        print(f"gbp-gtsam: error: {exc}", file=sys.stderr)  # --out folder or Dask scheduler
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as exc:
        from gbp_gtsam.scenarios.runs.runner import interrupt_cause

        print(f"gbp-gtsam: interrupted ({interrupt_cause(exc)}); finished cases are kept in "
              f"{out}/ (run again to resume)", file=sys.stderr)
        return EXIT_INTERRUPTED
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


def _list() -> int:
    from importlib import resources

    from gbp_gtsam.scenarios.config.scenario import load_scenario, shipped_scenarios

    data = resources.files("gbp_gtsam.scenarios.config") / "data"
    rows = [("name", "robots", "mode", "planner", "map", "duration", "file")]
    about = [""]
    for name in shipped_scenarios():
        s = load_scenario(name, check=False)
        about.append(s.description)
        rows.append(
            (
                name,
                str(s.robots.count),
                s.mode,
                s.planner,
                s.map.name,
                f"{s.duration:g} s",
                str(data / f"{name}.toml"),
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    for r, text in zip(rows, about, strict=True):
        print("  ".join(c.ljust(w) for c, w in zip(r[:-1], widths, strict=True)) + "  " + r[-1])
        if text:  # the scenario's description, indented under its row
            print(f"    {text}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (see :data:`EXIT_CODES`)."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command == "list":
        return _list()
    if args.command == "experiment":
        return _experiment(args, parser)
    if args.command == "view":
        return _view(args)
    scenario = _scenario_of(args)
    if isinstance(scenario, int):  # an exit code: the scenario or its changes are bad
        return scenario
    if args.steps is not None and args.steps < 1:
        parser.error(f"--steps must be >= 1, got {args.steps}")
    return _run(args, scenario)


def _view(args: argparse.Namespace) -> int:
    """``gbp-gtsam view DIR``."""
    from gbp_gtsam.viewer.command import picture_folder, view_folder

    if args.time is not None and args.png is None:
        print("gbp-gtsam: error: --time needs --png FILE", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        if args.png is not None:
            picture_folder(args.folder, args.png, time=args.time)
        else:
            view_folder(args.folder, open_browser=not args.no_open)
    except (FileNotFoundError, ValueError) as exc:  # not a results folder, or a corrupt one
        print(f"gbp-gtsam: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # e.g. a read-only folder: view.html cannot be written
        print(f"gbp-gtsam: error: {args.folder}: cannot write view.html: "
              f"{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_OK


def _scenario_of(args: argparse.Namespace) -> Any:
    """The scenario ``gbp-gtsam run`` asks for, with its options, presets and ``--set``
    changes applied and validated (its warnings printed), or :data:`EXIT_BAD_INPUT`."""
    import os

    from gbp_gtsam.scenarios.config.scenario import ScenarioError, ScenarioWarning, load_scenario

    changes: dict[str, Any] = {}
    for key, target in (
        ("mode", "mode"),
        ("planner", "planner"),
        ("seed", "seed"),
        ("duration", "duration"),
        ("robots", "robots__count"),
        ("comms_failure", "planning__comms_failure"),
        ("solver", "solver"),
    ):
        value = getattr(args, key)
        if value is not None:
            changes[target] = value
    if args.record_gap:
        changes["record_gap"] = True
    import warnings

    bad = next((d for d in args.import_path if not os.path.isdir(d)), None)
    if bad is not None:
        print(f"gbp-gtsam: error: --import-path {bad}: not a folder", file=sys.stderr)
        return EXIT_BAD_INPUT
    _import_paths(args.import_path)
    try:
        if args.preset:
            from gbp_gtsam.scenarios.config.presets import preset_changes

            changes.update(preset_changes(args.preset))
        from gbp_gtsam.scenarios.config.overrides import set_overrides

        changes.update(set_overrides(args.set))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ScenarioWarning)
            scenario = load_scenario(args.scenario, check=not changes)
            if changes:
                scenario = scenario.replace(**changes)
    except ScenarioError as exc:
        print(f"gbp-gtsam: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    for w in {str(w.message): w for w in caught if w.category is ScenarioWarning}:
        print(f"gbp-gtsam: warning: {w}", file=sys.stderr)
    return scenario


def _import_paths(dirs: Sequence[str]) -> None:
    """``--import-path``: each folder first on ``sys.path`` (and on ``PYTHONPATH``, for the
    robot processes of ``--runtime`` back ends), in the order given."""
    import os
    from pathlib import Path

    for d in reversed(dirs):
        sys.path.insert(0, str(Path(d).resolve()))
    if dirs:
        given = os.environ.get("PYTHONPATH", "")
        os.environ["PYTHONPATH"] = os.pathsep.join(
            [str(Path(d).resolve()) for d in dirs] + ([given] if given else [])
        )


def _run(args: argparse.Namespace, scenario: Any) -> int:
    """``gbp-gtsam run``: run ``scenario``, write its results, print the summary; the
    exit code says how it went. Every option is checked before the results folder is made;
    SIGTERM and SIGHUP stop the run as Ctrl-C does."""
    from pathlib import Path

    from gbp_gtsam.runtime.scenario import RuntimeArgumentError, check_arguments, runner_for
    from gbp_gtsam.scenarios.runs import (
        MARKER,
        OutputError,
        ResultsWriteError,
        default_output,
        signals_interrupt,
    )
    from gbp_gtsam.scenarios.runs.runner import interrupt_cause
    from gbp_gtsam.scenarios.world import NoPathFound, ThinWallError

    try:
        out = Path(args.out) if args.out else default_output(scenario.name)
        check_arguments(args)
        run_scenario = _runner(args, scenario, runner_for)
    except (OutputError, RuntimeArgumentError) as exc:
        print(f"gbp-gtsam: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        with signals_interrupt():
            report = run_scenario(
                scenario, out, steps=args.steps, progress=not args.no_progress,
                gif=not args.no_gif, keep_interrupted=True,
            )
    except (OutputError, ThinWallError) as exc:
        print(f"gbp-gtsam: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except NoPathFound as exc:
        print(f"gbp-gtsam: error: {_no_path(scenario, exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ResultsWriteError as exc:
        print(f"gbp-gtsam: error: {exc}", file=sys.stderr)
        return EXIT_WRITE_FAILED
    except KeyboardInterrupt as exc:
        cause = interrupt_cause(exc)
        if not out.is_dir() or (out / MARKER).exists():  # the writing had not begun
            left = f"{out}/ is as it was" if out.is_dir() else "nothing written"
            print(f"gbp-gtsam: interrupted ({cause}) before the run began; {left}",
                  file=sys.stderr)
        else:
            print(f"gbp-gtsam: interrupted ({cause}) before the results were complete; the "
                  f"files written are kept in {out}/, without run_complete.json (incomplete)",
                  file=sys.stderr)
        return EXIT_INTERRUPTED
    print(json.dumps(report.view("line"), default=float))  # (RunReport fields in "line")
    print(f"results in {out}/", file=sys.stderr)
    print(report.summary, file=sys.stderr)
    return _exit_code(report, args.accept_flagged)


def _runner(args: argparse.Namespace, scenario: Any, runner_for: Any) -> Any:
    """The run function of ``--runtime`` (its options checked: ``runner_for``)."""
    if args.runtime != "in-process":  # robots as nodes (docs/runtime.md)
        return runner_for(args, scenario)
    from gbp_gtsam.app import run_scenario

    return run_scenario


def _no_path(scenario: Any, exc: Any) -> str:
    """Why the global planner found no path (:class:`NoPathFound` ``exc``), in one paragraph:
    the start or goal closer to an obstacle than the path's clearance (radius plus
    ``rrtstar.margin``: no seed can help), or RRT*'s budget."""
    import numpy as np

    clearance = scenario.planning_clearance()
    radius = scenario.robots.radius
    for name, p in (("start", exc.start), ("goal", exc.goal)):
        c = float(scenario.map.clearance(np.asarray(p, float)[None])[0])
        if c < clearance:
            margin = clearance - radius
            culprit = (
                f"rrtstar.margin blocks the {name} whatever the seed or budget: lower it "
                f"below {c - radius:.3g} m"
                if margin > 0 and c >= radius
                else f"no seed or budget can help: move the {name} away from the obstacles"
            )
            return (
                f"{scenario.source}: planner = {scenario.planner!r} cannot leave the {name} "
                f"({p[0]:.3f}, {p[1]:.3f}): it is {c:.3g} m from the nearest obstacle or the "
                f"map's edge, closer than the clearance every global path keeps "
                f"(robots.radius + rrtstar.margin = {radius:g} + {margin:g} = {clearance:g} "
                f"m); {culprit}"
            )
    return (
        f"{scenario.source}: planner = {scenario.planner!r} found no global path within its "
        f"budget: {exc}; try another seed or planner"
    )


def _exit_code(r: RunReport, accept_flagged: bool) -> int:
    """A finished run's exit code from its report (flagged robots reported)."""
    if r.outcome == "interrupted":
        return EXIT_INTERRUPTED
    if r.outcome == "failed":  # the networked runtime could not answer (docs/runtime.md)
        print(f"gbp-gtsam: the run stopped: {r.error}", file=sys.stderr)
        return EXIT_FLAGGED
    if (r.runtime or {}).get("flagged"):
        print(
            "gbp-gtsam: the runtime flagged the run (not the exact synchronous answer): "
            + ", ".join((r.runtime or {})["flags"]),
            file=sys.stderr,
        )
        if not accept_flagged:
            return EXIT_FLAGGED
    if r.outcome == "diverged" or r.robots_flagged:
        print(
            f"gbp-gtsam: {r.robots_flagged} robot(s) flagged by the guard "
            f"({', '.join(f'{n} {k}' for k, n in r.flags.items() if n)})"
            + (f"; the run stopped: {r.error}" if r.outcome == "diverged" else ""),
            file=sys.stderr,
        )
        if not accept_flagged:
            return EXIT_FLAGGED
    if not r.all_arrived:
        return EXIT_NOT_ARRIVED
    return EXIT_OK
