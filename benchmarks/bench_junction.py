"""The junction at size: CPU ms per timestep against the robots alive.

Runs ``junction`` (or ``--scenario NAME`` with ``--set KEY=VALUE`` changes; mode ``pt``
unless ``--mode``) with ``--robots`` robots for
``--duration`` simulated seconds and prints, per window of ``--window`` timesteps, the
robots alive (mean), the inter-robot copies of the engine, and the CPU milliseconds
(``time.process_time``: the machine may be shared) per timestep, split into the
planner's solve (``Simulator.plan``), the rest of the simulator's timestep (motion,
record) and the runner's spawn pass. ``--profile FILE`` also writes a cProfile of the
whole run (read it with ``python -m pstats FILE``) and prints its top entries.

    PYTHONPATH=. python benchmarks/bench_junction.py --robots 400 --duration 250
    PYTHONPATH=. python benchmarks/bench_junction.py --robots 1200 --duration 700 --window 500

``--compare`` instead runs the scenario twice in lockstep, one timestep of each in turn
(both see the same load on a shared machine), one with the at-size fast paths and one
without them (the generic, checked linearisation of the unary tracking and obstacle kinds
instead of their batch-last fast paths), and prints the ratio of their solve times (the
trajectories are the same: checked).

``--compare-reach`` runs the scenario twice in lockstep the same way, one with the planner's
reach watch and kept receptions (``TeamEngine.watch_reach``, ``skip_kept_receptions``: the
copies that cannot be within ``d_safe`` are neither tested nor updated) and one without
(every copy tested at every external pass, every down link's receptions formed again), and
prints per window the copies, the active ones (within ``d_safe``, sending) and the solve's
CPU ms per timestep of each (the trajectories are the same: checked at every timestep).

    PYTHONPATH=. python benchmarks/bench_junction.py --robots 1200 --duration 330 --window 300 \
        --set planning__comms_failure=0.2 seed=1 planner=sp --compare-reach

``--against DIR`` steps the same scenario in two child processes in lockstep, one on this
checkout's package and one on ``DIR``'s (e.g. ``git worktree add --detach DIR main``), a
chunk of ``--chunk`` timesteps of each in turn (both see the same load on a shared
machine), and prints per window the robots alive, the copies and the active ones (within
``d_safe``, sending) and each side's solve CPU ms per timestep; the robots' states are
checked equal (bytes) after every chunk:

    PYTHONPATH=. python benchmarks/bench_junction.py --robots 1200 --duration 700 --window 1000 \
        --set planning__comms_failure=0.2 seed=1 planner=sp --against /work/before-slots
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
import io
import json
import os
import pstats
import subprocess
import sys
import time

import numpy as np

from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import ScenarioRunner

#: the scenario and its changes (``--scenario``, ``--set``); the junction by default
_SCENARIO: dict = {"name": "junction", "changes": {}}


def _scenario(robots: int, duration: float, mode: str):
    sc = load_scenario(_SCENARIO["name"])
    return sc.replace(mode=mode, robots__count=robots, duration=duration, **_SCENARIO["changes"])


def _value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


class _Clock:
    """CPU seconds spent inside the wrapped methods, by label."""

    def __init__(self) -> None:
        self.spent: dict[str, float] = {}

    def wrap(self, obj: object, name: str, label: str) -> None:
        fn = getattr(obj, name)

        def timed(*a, **k):
            t = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                self.spent[label] = self.spent.get(label, 0.0) + time.process_time() - t

        setattr(obj, name, timed)


class _FastPaths:
    """Switches the at-size fast paths off and on (the tracking and obstacle kinds'
    batch-last linearisation; off: the engine's generic, checked ``linearize``)."""

    def __init__(self) -> None:
        from gbp_gtsam.factors.obstacle import ObstacleFactor
        from gbp_gtsam.factors.tracking import TrackingFactor

        kinds = (TrackingFactor, ObstacleFactor)
        self.saved = [(cls, cls.__dict__["linearize_batch_last"]) for cls in kinds]

    def set(self, on: bool) -> None:
        for cls, fn in self.saved:
            if on:
                cls.linearize_batch_last = fn  # type: ignore[method-assign]
            elif "linearize_batch_last" in cls.__dict__:
                delattr(cls, "linearize_batch_last")


def compare(robots: int, duration: float, mode: str) -> tuple[float, float, int]:
    """Two runs of the same scenario stepped in lockstep, one with the fast paths and one
    without, so both see the same load on a shared machine; returns their solve CPU
    seconds ``(with, without)`` and the timesteps (the trajectories are the same)."""
    sc = _scenario(robots, duration, mode)
    fast = _FastPaths()
    runners = [ScenarioRunner(sc), ScenarioRunner(sc)]
    spent = [0.0, 0.0]
    for r in runners:
        r.start()
    n = int(np.ceil(duration / runners[0].config.planning.dt - 1e-9))
    try:
        for _ in range(n):
            for j, r in enumerate(runners):
                fast.set(j == 0)
                t = time.process_time()
                r.sim.plan()
                spent[j] += time.process_time() - t
                r.sim._advance()
                r.sim.time += r.config.planning.dt
                r.sim.step_index += 1
                r.sim.record()
                r.spawn_due()
            if runners[0].done():
                break
    finally:
        fast.set(True)
    a, b = (r.sim.trajectory[-1] for r in runners)
    assert np.array_equal(np.asarray(a), np.asarray(b)), "the two runs differ"
    return spent[0], spent[1], runners[0].sim.step_index


def _reach_switch(on: bool) -> None:
    from gbp_gtsam.scenarios.planning.batched import TeamEngine

    TeamEngine.watch_reach = on
    TeamEngine.skip_kept_receptions = on


def compare_reach(robots: int, duration: float, mode: str, window: int) -> None:
    """The reach watch on and off in lockstep (module docstring); prints the windows."""
    sc = _scenario(robots, duration, mode)
    runners = [ScenarioRunner(sc), ScenarioRunner(sc)]  # [with, without]
    for r in runners:
        r.start()
    n = int(np.ceil(duration / runners[0].config.planning.dt - 1e-9))
    win = np.zeros(5)  # alive, copies, active, with, without
    tot = np.zeros(2)
    try:
        for i in range(n):
            for j, r in enumerate(runners):
                _reach_switch(j == 0)
                t = time.process_time()
                r.sim.plan()
                spent = time.process_time() - t
                win[3 + j] += spent
                tot[j] += spent
                r.sim._advance()
                r.sim.time += r.config.planning.dt
                r.sim.step_index += 1
                r.sim.record()
                r.spawn_due()
            a, b = runners
            assert [x.state.tobytes() for x in a.sim.robots] == [
                x.state.tobytes() for x in b.sim.robots
            ], "the two runs differ"
            eng = a.sim.engine
            win[0] += len(a.sim.robots)
            win[1] += a.sim.inter_robot_copies
            if eng is not None and a.sim.inter_robot_copies:
                win[2] += int(eng.group("inter_robot").active.sum())
            k = (i + 1) % window or window
            if (i + 1) % window == 0 or i + 1 == n or a.done():
                w = win / k
                print(
                    f"t {a.sim.time:7.1f} s  alive {w[0]:6.1f}  copies {w[1]:8.0f}  active "
                    f"{w[2]:7.0f}  solve ms/step: with the watch {1e3 * w[3]:7.1f}, without "
                    f"{1e3 * w[4]:7.1f}  ({w[4] / max(w[3], 1e-12):.2f}x)",
                    flush=True,
                )
                win[:] = 0.0
            if a.done():
                break
    finally:
        _reach_switch(True)
    steps = runners[0].sim.step_index
    print(
        f"{_SCENARIO['name']} {mode} robots {robots} duration {duration:g} s, {steps} timesteps "
        f"in lockstep, solve CPU: with the watch {tot[0]:.1f} s "
        f"({1e3 * tot[0] / steps:.1f} ms/step), without {tot[1]:.1f} s "
        f"({1e3 * tot[1] / steps:.1f} ms/step): {tot[1] / max(tot[0], 1e-12):.2f}x"
    )


def run(
    robots: int,
    duration: float,
    mode: str,
    window: int,
    quiet: bool = False,
    prof: cProfile.Profile | None = None,
    profile_from: float = 0.0,
) -> dict:
    """One run; ``prof`` (if given) profiles the timesteps from ``profile_from`` s on."""
    sc = _scenario(robots, duration, mode)
    t0 = time.process_time()
    runner = ScenarioRunner(sc)
    sim = runner.sim
    clock = _Clock()
    clock.wrap(sim, "plan", "plan")
    clock.wrap(sim, "step", "step")
    clock.wrap(runner, "spawn_due", "spawn")
    rows: list[tuple] = []
    acc = {"alive": 0, "copies": 0, "active": 0, "n": 0}
    last = dict(clock.spent)
    t_last = time.process_time()

    profiling = False
    if prof is not None and profile_from <= 0.0:
        prof.enable()
        profiling = True

    def progress(i: int, n: int) -> None:
        nonlocal last, t_last, profiling
        if prof is not None and not profiling and sim.time >= profile_from - 1e-9:
            prof.enable()
            profiling = True
        acc["alive"] += len(sim.robots)
        acc["copies"] += sim.inter_robot_copies
        if sim.engine is not None and sim.inter_robot_copies:
            acc["active"] += int(sim.engine.group("inter_robot").active.sum())
        acc["n"] += 1
        if acc["n"] < window and i < n:
            return
        now = time.process_time()
        k = acc["n"]
        d = {lab: clock.spent.get(lab, 0.0) - last.get(lab, 0.0) for lab in clock.spent}
        row = (
            round(sim.time, 1),
            acc["alive"] / k,
            acc["copies"] / k,
            1e3 * (now - t_last) / k,
            1e3 * d["plan"] / k,
            1e3 * (d["step"] - d["plan"]) / k,
            1e3 * d["spawn"] / k,
            len(runner.pending),
            acc["active"] / k,
        )
        rows.append(row)
        if not quiet:
            print(
                f"t {row[0]:7.1f} s  alive {row[1]:6.1f}  copies {row[2]:8.0f}  "
                f"active {row[8]:7.0f}  "
                f"ms/step {row[3]:8.1f}  (plan {row[4]:7.1f}  rest {row[5]:6.1f}  "
                f"spawn {row[6]:6.1f})  pending {row[7]}",
                flush=True,
            )
        last, t_last = dict(clock.spent), now
        acc.update(alive=0, copies=0, active=0, n=0)

    runner.run(progress=progress)
    if profiling:
        prof.disable()
    total = time.process_time() - t0
    steps = sim.step_index
    return {
        "rows": rows,
        "cpu": total,
        "steps": steps,
        "plan": clock.spent.get("plan", 0.0),
        "spawned": len(runner.paths),
        "finished": len(sim.finished),
        "outcome": runner.outcome,
    }


def serve(robots: int, duration: float, mode: str) -> None:
    """The child of ``--against``: reads a number of timesteps per line on stdin, steps
    them and answers one JSON line per timestep (its solve CPU, robots alive, copies,
    active copies), then one with the digest of the robots' states and whether the run
    is done."""
    runner = ScenarioRunner(_scenario(robots, duration, mode))
    sim = runner.sim
    clock = _Clock()
    clock.wrap(sim, "plan", "plan")
    n = int(np.ceil(duration / runner.config.planning.dt - 1e-9))
    runner.start()
    for line in sys.stdin:
        for _ in range(int(line)):
            if sim.step_index >= n or runner.done():
                break
            before = clock.spent.get("plan", 0.0)
            runner.step()
            eng = sim.engine
            copies = sim.inter_robot_copies
            active = int(eng.group("inter_robot").active.sum()) if eng and copies else 0
            step = {"plan": clock.spent["plan"] - before, "alive": len(sim.robots)}
            print(json.dumps({**step, "copies": copies, "active": active, "t": sim.time}))
        digest = hashlib.sha256(b"".join(r.state.tobytes() for r in sim.robots)).hexdigest()
        done = sim.step_index >= n or runner.done()
        print(json.dumps({"digest": digest, "done": done, "steps": sim.step_index}), flush=True)


def _child(tree: str, argv: list[str]) -> subprocess.Popen[str]:
    """A ``--serve`` child of this file on the package of checkout ``tree``."""
    env = {**os.environ, "PYTHONPATH": os.path.abspath(tree)}
    return subprocess.Popen(
        [sys.executable, os.path.abspath(__file__), "--serve", *argv],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env,
    )


def _chunk(p: subprocess.Popen[str], k: int) -> tuple[list[dict], dict]:
    """Step child ``p`` by ``k`` timesteps: its per-timestep records and its digest."""
    assert p.stdin is not None and p.stdout is not None
    p.stdin.write(f"{k}\n")
    p.stdin.flush()
    rows = []
    while True:
        rec = json.loads(p.stdout.readline())
        if "digest" in rec:
            return rows, rec
        rows.append(rec)


def against(other: str, argv: list[str], window: int, chunk: int) -> None:
    """This checkout and ``other`` in lockstep (module docstring); prints the windows."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    kids = [_child(here, argv), _child(other, argv)]
    win: list[dict] = []
    tot = [0.0, 0.0]
    steps = 0

    def flush() -> None:
        if not win:
            return
        k = len(win)
        mean = {key: sum(r[key] for r in win) / k for key in ("alive", "copies", "active")}
        a = 1e3 * sum(r["plan"] for r in win) / k
        b = 1e3 * sum(r["plan_other"] for r in win) / k
        print(
            f"t {win[-1]['t']:7.1f} s  alive {mean['alive']:6.1f}  copies {mean['copies']:8.0f}"
            f"  active {mean['active']:7.0f}  solve ms/step: this {a:7.1f}, {other} {b:7.1f}"
            f"  ({b / max(a, 1e-12):.2f}x)",
            flush=True,
        )
        win.clear()

    try:
        while True:
            (ra, da), (rb, db) = _chunk(kids[0], chunk), _chunk(kids[1], chunk)
            if da["digest"] != db["digest"] or len(ra) != len(rb):
                raise SystemExit(f"the two checkouts' runs differ at timestep {da['steps']}")
            for x, y in zip(ra, rb, strict=True):
                win.append({**x, "plan_other": y["plan"]})
                tot[0] += x["plan"]
                tot[1] += y["plan"]
                steps += 1
                if len(win) == window:
                    flush()
            if da["done"]:
                break
        flush()
    finally:
        for p in kids:
            if p.stdin is not None:
                p.stdin.close()
            p.wait()
    print(
        f"{_SCENARIO['name']} {' '.join(argv)}: {steps} timesteps in lockstep, solve CPU: "
        f"this {tot[0]:.1f} s ({1e3 * tot[0] / max(steps, 1):.1f} ms/step), {other} "
        f"{tot[1]:.1f} s ({1e3 * tot[1] / max(steps, 1):.1f} ms/step): "
        f"{tot[1] / max(tot[0], 1e-12):.2f}x"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robots", type=int, default=400)
    ap.add_argument("--duration", type=float, default=250.0)
    ap.add_argument("--mode", default="pt")
    ap.add_argument("--window", type=int, default=250, help="timesteps per printed row")
    ap.add_argument("--profile", metavar="FILE")
    ap.add_argument("--profile-from", type=float, default=0.0, metavar="T",
                    help="profile only the timesteps from T simulated seconds on")
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--compare", action="store_true")
    ap.add_argument("--compare-reach", action="store_true",
                    help="the planner's reach watch on and off, in lockstep")
    ap.add_argument("--no-reach", action="store_true",
                    help="run without the reach watch (the baseline of --compare-reach)")
    ap.add_argument("--against", metavar="DIR",
                    help="another checkout, stepped in lockstep in a child process")
    ap.add_argument("--chunk", type=int, default=10, help="timesteps per turn (--against)")
    ap.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--scenario", default="junction", help="a shipped scenario (junction)")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="Scenario.replace changes, e.g. planner=sp robots__radius=1")
    args = ap.parse_args()
    _SCENARIO["name"] = args.scenario
    _SCENARIO["changes"] = {k: _value(v) for k, v in (kv.split("=", 1) for kv in args.set)}
    if args.serve:
        serve(args.robots, args.duration, args.mode)
        return
    if args.against:
        argv = ["--robots", str(args.robots), "--duration", str(args.duration), "--mode",
                args.mode, "--scenario", args.scenario, "--set", *args.set]
        against(args.against, argv, args.window, args.chunk)
        return
    if args.compare_reach:
        compare_reach(args.robots, args.duration, args.mode, args.window)
        return
    _reach_switch(not args.no_reach)
    if args.compare:
        with_fast, without, steps = compare(args.robots, args.duration, args.mode)
        print(
            f"{args.scenario} {args.mode} robots {args.robots} duration {args.duration:g} s, "
            f"lockstep comparison, solve CPU per timestep: with the fast paths "
            f"{1e3 * with_fast / steps:.1f} ms, without {1e3 * without / steps:.1f} ms: "
            f"{without / max(with_fast, 1e-12):.2f}x"
        )
        return
    prof = cProfile.Profile() if args.profile else None
    res = run(args.robots, args.duration, args.mode, args.window, False, prof, args.profile_from)
    if prof is not None:
        prof.dump_stats(args.profile)
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(args.top)
        print(s.getvalue())
    alive = np.array([r[1] for r in res["rows"]])
    print(
        f"{args.scenario} {args.mode} robots {args.robots} duration {args.duration:g} s: "
        f"{res['steps']} timesteps, CPU {res['cpu']:.1f} s "
        f"({1e3 * res['cpu'] / max(res['steps'], 1):.1f} ms/step, solve "
        f"{1e3 * res['plan'] / max(res['steps'], 1):.1f} ms/step), peak alive "
        f"{alive.max() if alive.size else 0:.0f}, spawned {res['spawned']}, "
        f"finished {res['finished']}, {res['outcome']}"
    )


if __name__ == "__main__":
    main()
