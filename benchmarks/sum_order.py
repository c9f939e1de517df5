"""How far the planner's trajectories move when only the order of a sum changes.

Every belief is a sum of messages; a variable's inter-robot copies are summed in the order
of their slots (:mod:`~gbp_gtsam.scenarios.planning.slots`), which a fresh slot table sorts
by pair. This runs a scenario twice, the second time with every fresh slot table laid out
in reverse (the same copies, the same messages, each variable's copies summed the other
way round: a change in the last bits of a belief) and prints how far the robots' recorded
positions are apart: the first record that differs and the largest gap at a quarter, half
and the end of the run. It measures whether "the same numbers to rounding" can be asked of
a change that reorders sums (e.g. robot slots kept across spawns and despawns).

    PYTHONPATH=. python benchmarks/sum_order.py
    PYTHONPATH=. python benchmarks/sum_order.py --scenario junction --steps 300 \\
        --set mode=pt robots__count=40 planning__comms_failure=0.3
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np
from bench_junction import _value  # the same --set parsing as that benchmark

from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.planning import batched, slots
from gbp_gtsam.scenarios.planning.links import Links
from gbp_gtsam.scenarios.runs import ScenarioRunner

_FRESH = slots.fresh_slots


def _reversed(links: Links) -> Links:
    """A fresh slot table with its pairs' slots in reverse order (twins remapped)."""
    P = links.a.size
    r = np.arange(P)[::-1]
    return _FRESH(Links(links.a[r], links.b[r], links.code[r], (P - 1 - links.twin)[r],
                        links.up[r]))


def _positions(name: str, changes: dict, steps: int, reverse: bool) -> np.ndarray:
    batched.fresh_slots = _reversed if reverse else _FRESH  # type: ignore[attr-defined]
    try:
        rec = ScenarioRunner(load_scenario(name).replace(**changes)).run(steps=steps)
    finally:
        batched.fresh_slots = _FRESH  # type: ignore[attr-defined]
    return np.asarray(rec.positions)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="circle")
    ap.add_argument("--steps", type=int, default=120)
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    changes = {k: _value(v) for k, v in (kv.split("=", 1) for kv in args.set)}
    warnings.simplefilter("ignore")  # (the scenario's own warnings: the same both times)
    a = _positions(args.scenario, changes, args.steps, False)
    b = _positions(args.scenario, changes, args.steps, True)
    if a.shape != b.shape:
        print(f"{args.scenario}: the runs differ in shape {a.shape} against {b.shape}")
        return
    gap = np.nanmax(np.abs(a - b).reshape(a.shape[0], -1), axis=1, initial=0.0)
    moved = np.flatnonzero(gap > 0)
    at = [float(gap[int(q * (gap.size - 1))]) for q in (0.25, 0.5, 1.0)]
    first = int(moved[0]) if moved.size else None
    there = f" (by {gap[first]:.3g} m)" if first is not None else ""
    print(
        f"{args.scenario} {' '.join(args.set)} ({args.steps} steps): first record that "
        f"differs {first}{there}, largest position gap (m) at 1/4, 1/2 and the end of the "
        f"run {at[0]:.3g}, {at[1]:.3g}, {at[2]:.3g}"
    )


if __name__ == "__main__":
    main()
