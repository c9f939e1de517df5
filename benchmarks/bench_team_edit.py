"""What a spawn and a despawn cost the batched planner, against a timestep without one.

A block of ``N`` robots on a square grid (``--spacing`` m apart, all heading the same way,
``r_comms`` = 20 m: a jam's density of links) is stepped; then, in turn, a timestep with
no change, one after a robot left (the first in the list: the engine's slots all shift) and
one after a robot spawned beside the block (it is new: warm start). Each kind is timed
``--repeat`` times (CPU of the simulator's solve, and of ``TeamEngine._build`` within it:
the engine's upkeep) and the medians are printed with the copies:

    PYTHONPATH=. python benchmarks/bench_team_edit.py --robots 40 100 200

The difference between a despawn's or a spawn's timestep and a plain one is what the
change costs: today a new engine is built and every surviving factor's messages carried
over (:meth:`~gbp_gtsam.scenarios.planning.batched.TeamEngine._build`).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from gbp_gtsam.scenarios.planning.batched import TeamEngine
from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig, Simulator


def _block(n: int, spacing: float) -> Simulator:
    """``n`` robots on a square grid ``spacing`` m apart, each heading 60 m along +x."""
    cfg = PlannerConfig.gbpplanner_circle(
        dt=0.1, r_comms=20.0, sigma_dynamics=0.1, sigma_inter_robot=0.01,
        internal_iterations=10, external_iterations=10, seed=2,
    )
    sim = Simulator(cfg)
    side = int(np.ceil(np.sqrt(n)))
    for i in range(n):
        p = spacing * np.array([i % side, i // side], dtype=float)
        sim.spawn(p, p + np.array([60.0, 0.0]))
    return sim


class _BuildClock:
    """CPU seconds in ``TeamEngine._build`` since the last read."""

    def __init__(self) -> None:
        self.spent = 0.0
        self._fn = TeamEngine._build

        def timed(team: TeamEngine, links):  # type: ignore[no-untyped-def]
            t = time.process_time()
            try:
                return self._fn(team, links)
            finally:
                self.spent += time.process_time() - t

        TeamEngine._build = timed  # type: ignore[method-assign]

    def read(self) -> float:
        out, self.spent = self.spent, 0.0
        return out


def measure(n: int, spacing: float, repeat: int, warm: int) -> dict[str, float]:
    """Median solve and upkeep CPU ms of the three kinds of timestep at ``n`` robots."""
    sim = _block(n, spacing)
    clock = _BuildClock()
    for _ in range(warm):
        sim.step()
    clock.read()
    cpu: dict[str, list[float]] = {k: [] for k in ("plain", "despawn", "spawn")}
    build: dict[str, list[float]] = {k: [] for k in cpu}
    x0 = -6.0
    for j in range(repeat):
        for kind in cpu:
            if kind == "despawn":
                sim.robots.pop(0)
            elif kind == "spawn":
                p = np.array([x0 - 3.0 * j, -6.0])
                sim.spawn(p, p + np.array([60.0, 0.0]))
            t = time.process_time()
            sim.plan()
            cpu[kind].append(time.process_time() - t)
            build[kind].append(clock.read())
            sim._advance()
            sim.time += sim.cfg.planning.dt
    out = {k: 1e3 * statistics.median(v) for k, v in cpu.items()}
    out.update({f"{k}_build": 1e3 * statistics.median(v) for k, v in build.items()})
    out["copies"] = sim.inter_robot_copies
    out["robots"] = len(sim.robots)
    TeamEngine._build = clock._fn  # type: ignore[method-assign]
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robots", type=int, nargs="+", default=[40, 100, 200])
    ap.add_argument("--spacing", type=float, default=4.0, help="grid spacing (m)")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--warm", type=int, default=3, help="timesteps before timing")
    args = ap.parse_args()
    for n in args.robots:
        r = measure(n, args.spacing, args.repeat, args.warm)
        print(
            f"{n:5d} robots, {r['copies']:8d} copies: solve CPU ms (upkeep _build in it) "
            f"plain {r['plain']:7.1f} ({r['plain_build']:5.1f}), despawn {r['despawn']:7.1f} "
            f"({r['despawn_build']:5.1f}), spawn {r['spawn']:7.1f} ({r['spawn_build']:5.1f})",
            flush=True,
        )


if __name__ == "__main__":
    main()
