"""Command line: ``gbp-gtsam run SCENARIO [options]`` (also ``python -m gbp_gtsam``).

SCENARIO is a shipped scenario (``gbp-gtsam list``) or the path to a scenario TOML file.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence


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
    return parser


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
    return 0
