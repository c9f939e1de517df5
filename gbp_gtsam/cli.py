"""Command line: ``gbp-gtsam run circle --robots N --seed S --out DIR``."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    parser = argparse.ArgumentParser(prog="gbp-gtsam", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scenario")
    run.add_argument("scenario", choices=["circle"])
    run.add_argument("--robots", type=int, default=20)
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--out", required=True, help="results folder")
    run.add_argument("--steps", type=int, default=1000, help="max timesteps")
    run.add_argument("--gamma", type=float, default=0.0, help="comms failure probability")
    run.add_argument("--solver", choices=["gbp", "lm"], default="gbp")
    run.add_argument("--record-gap", action="store_true", help="distributed-vs-LM gap")
    run.add_argument("--no-progress", action="store_true")
    run.add_argument("--no-gif", action="store_true")
    args = parser.parse_args(argv)
    from gbp_gtsam.scenarios.circle import run_circle
    from gbp_gtsam.scenarios.simulator import PlannerConfig

    if args.robots < 1:
        parser.error(f"--robots must be >= 1, got {args.robots}")
    try:
        cfg = PlannerConfig(
            seed=args.seed, gamma=args.gamma, solver=args.solver, record_gap=args.record_gap
        )
    except ValueError as e:
        parser.error(str(e))
    m = run_circle(
        args.robots, args.out, cfg, steps=args.steps,
        progress=not args.no_progress, gif=not args.no_gif,
    )
    summary = {k: m[k] for k in ("robots", "steps", "makespan_s", "interrobot_collisions")}
    print(json.dumps(summary))
    return 0
