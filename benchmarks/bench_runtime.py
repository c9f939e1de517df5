"""The cost of the network: robots as Zenoh nodes against the in-process batched engine.

For each team size (the circle scenario, same seed), the same timesteps run three ways:

* ``batched``: the in-process Simulator (all robots in one GBPEngine);
* ``per-robot``: one planner per robot, messages exchanged in memory (one process);
* ``zenoh``: one node per robot, ``--nodes-per-process`` per worker process, every
  inter-robot message a datagram over Zenoh (peer mode, loopback TCP).

Reported per size: ms per timestep of each, the networked timestep's latency (median and
95th percentile: STEP commands out to the last REPLY in), robot-to-robot messages per
second (blocks sent / networked solve time), bytes per message (one datagram: header,
body, CRC), and the time to start the worker processes. The networked run is checked to
equal the per-robot one (it must: same arithmetic, float64 bits on the wire).

Run from the repository root::

    PYTHONPATH=. python benchmarks/bench_runtime.py                  # 8, 20, 50 robots
    PYTHONPATH=. python benchmarks/bench_runtime.py --robots 8 --steps 5
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from gbp_gtsam.runtime import wire
from gbp_gtsam.runtime.local import PerRobotSimulator
from gbp_gtsam.runtime.network import NetworkedSimulator
from gbp_gtsam.runtime.options import RuntimeOptions
from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import ScenarioRunner


def _runner(n: int, cls=None, **kw) -> ScenarioRunner:
    sc = load_scenario("circle").replace(robots__count=n)
    r = ScenarioRunner(sc)
    if cls is not None:
        r.sim = cls(r.config, r.field, bounds=tuple(sc.map.bounds), **kw)
    r.spawn_due()
    return r


def _timed(r: ScenarioRunner, steps: int) -> np.ndarray:
    secs = []
    for _ in range(steps):
        t = time.perf_counter()
        r.sim.step()
        secs.append(time.perf_counter() - t)
    return np.asarray(secs)


def bench(n: int, steps: int, per: int) -> dict:
    batched = _timed(_runner(n), steps)
    local = _runner(n, PerRobotSimulator)
    per_robot = _timed(local, steps)
    net = _runner(n, NetworkedSimulator, capacity=n, options=RuntimeOptions(nodes_per_process=per))
    try:
        t = time.perf_counter()
        rt = net.sim.start()
        start = time.perf_counter() - t
        zen = _timed(net, steps)
        stats = rt.stats()
    finally:
        net.sim.close()
    same = all(
        np.array_equal(a.mean, b.mean)
        for a, b in zip(local.sim.robots, net.sim.robots, strict=True)
    )
    K = net.sim.K
    size = len(wire.encode(wire.MSG, 0, 0, 1, 0, 0, {"block": np.zeros((K - 1, 24))}))
    sent = sum(r["sent"] for r in stats["robots"].values())
    solve = float(np.sum(net.sim.solver.step_seconds))
    lat = np.asarray(net.sim.solver.step_seconds) * 1e3
    return {
        "robots": n,
        "workers": rt.n_workers,
        "K": K,
        "timesteps": steps,
        "ms_batched": float(batched.mean() * 1e3),
        "ms_per_robot": float(per_robot.mean() * 1e3),
        "ms_zenoh": float(zen.mean() * 1e3),
        "latency_ms_p50": float(np.median(lat)),
        "latency_ms_p95": float(np.percentile(lat, 95)),
        "messages": sent,
        "messages_per_s": sent / solve,
        "bytes_per_message": size,
        "start_s": start,
        "zenoh_equals_per_robot": same,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, nargs="+", default=[8, 20, 50])
    ap.add_argument("--steps", type=int, default=10, help="timesteps per run")
    ap.add_argument("--nodes-per-process", type=int, default=8)
    ap.add_argument("--json", default=None, help="also write the rows here")
    a = ap.parse_args()
    print(f"# {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} cores, "
          f"circle scenario, {a.steps} timesteps, {a.nodes_per_process} nodes per process")
    head = (f"{'robots':>6} {'procs':>5} {'batched':>9} {'per-robot':>9} {'zenoh':>9} "
            f"{'p50':>8} {'p95':>8} {'msg/s':>8} {'B/msg':>6} {'start':>6} equal")
    print(head + "\n" + " " * 13 + "ms/timestep" + " " * 20 + "latency ms")
    rows = []
    for n in a.robots:
        r = bench(n, a.steps, a.nodes_per_process)
        rows.append(r)
        print(f"{r['robots']:>6} {r['workers']:>5} {r['ms_batched']:>9.1f} "
              f"{r['ms_per_robot']:>9.1f} {r['ms_zenoh']:>9.1f} {r['latency_ms_p50']:>8.1f} "
              f"{r['latency_ms_p95']:>8.1f} {r['messages_per_s']:>8.0f} "
              f"{r['bytes_per_message']:>6} {r['start_s']:>5.1f}s {r['zenoh_equals_per_robot']}",
              flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
