"""Robots as worker processes over Zenoh (loopback, peer mode): equal to the in-process
run without faults, complete and counted with injected faults, surviving a killed
process."""

import numpy as np
import pytest

pytest.importorskip("zenoh")

from runtime_helpers import lockstep, max_mean_gap, runner  # noqa: E402

from gbp_gtsam.runtime import wire  # noqa: E402
from gbp_gtsam.runtime.local import PerRobotSimulator  # noqa: E402
from gbp_gtsam.runtime.network import NetworkedSimulator, ZenohGBP  # noqa: E402
from gbp_gtsam.runtime.options import Faults, LinkFaults, RuntimeOptions  # noqa: E402


def networked(name, robots, **opt):
    return runner(name, robots, NetworkedSimulator, capacity=robots, options=RuntimeOptions(**opt))


def totals(stats):
    rows = list(stats["robots"].values())
    return {k: sum(r[k] for r in rows) for k in rows[0]}


def test_no_faults_equals_in_process_and_drops_foreign_datagrams(no_leaks):
    a = runner("circle", 8)  # the batched engine
    b = runner("circle", 8, PerRobotSimulator)
    c = networked("circle", 8, nodes_per_process=3)  # 3 processes
    gaps_batched, gaps_local = [], []
    try:
        rt = c.sim.solver.start(c.sim)
        no_leaks.extend(rt.launcher.pids())
        # foreign or malformed datagrams on robots' keys: counted and dropped
        p = rt.prefix
        rt._put(f"{p}/r/0/m", b"not a datagram at all" * 3)
        rt._put(
            f"{p}/r/1/m",
            wire.encode(wire.MSG, rt.run ^ 1, 5, 1, 0, 0, {"block": np.zeros((c.sim.K - 1, 24))}),
        )
        rt._put(
            f"{p}/r/2/m",
            wire.encode(wire.MSG, rt.run, 5, 3, 0, 0, {"block": np.zeros((c.sim.K - 1, 24))}),
        )
        rt._put(
            f"{p}/r/4/m", wire.encode(wire.MSG, rt.run, 5, 4, 0, 0, {"block": np.zeros((3, 24))})
        )

        def check(rs, i):
            gaps_batched.append(max_mean_gap(rs[0], rs[2]))
            gaps_local.append(max_mean_gap(rs[1], rs[2]))

        lockstep([a, b, c], 5, check)
        stats = rt.stats()
    finally:
        c.sim.close()
    assert max(gaps_local) == 0.0  # the same arithmetic, float64 bits on the wire
    assert max(gaps_batched) < 1e-9
    t = totals(stats)
    assert t["sent"] == c.sim.solver.expected_blocks > 0
    assert t["received"] == t["fresh"] == t["sent"]
    assert t["lost"] == t["missed"] == t["late"] == 0
    assert all(r["steps"] == 5 for r in stats["robots"].values())
    dropped = {k: sum(w[k] for w in stats["workers"].values()) for k in wire.REASONS}
    assert dropped["magic"] == dropped["run"] == dropped["address"] == dropped["body"] == 1


def test_loss_delay_reordering_complete_and_counts_add_up(no_leaks):
    faults = Faults(
        LinkFaults(loss=0.2, delay=0.002, jitter=0.01, reorder=0.2, reorder_delay=0.03),
        links=((0, 1, LinkFaults(loss=1.0)),),  # one directed link never delivers
        seed=4,
    )
    c = networked("circle", 8, nodes_per_process=4, round_timeout=0.1, faults=faults)
    try:
        no_leaks.extend(c.sim.solver.start(c.sim).launcher.pids())
        c.run(6)
        stats = c.sim.solver.runtime.stats()
    finally:
        c.sim.close()
    assert c.outcome == "completed" and c.sim.step_index == 6
    R = stats["robots"]
    assert all(r["steps"] == 6 for r in R.values())
    t = totals(stats)
    assert t["sent"] == c.sim.solver.expected_blocks
    assert t["sent"] - t["lost"] == t["received"]  # every block not lost arrived
    for r in R.values():  # and each was used, superseded, expired or is still waiting
        assert (
            r["received"]
            == r["fresh"] + r["late"] + r["superseded"] + r["expired"] + (r["pending"])
        )
    assert 0.1 < t["lost"] / t["sent"] < 0.35
    assert t["reordered"] > 0 and t["missed"] > 0 and t["delayed"] > 0
    assert np.isfinite(np.stack([r.mean for r in c.sim.robots])).all()


@pytest.mark.slow
def test_killed_worker_is_restarted_and_its_robots_rejoin(no_leaks):
    c = networked("circle", 6, nodes_per_process=3, round_timeout=0.3)
    try:
        rt = c.sim.solver.start(c.sim)
        no_leaks.extend(rt.launcher.pids())
        c.spawn_due()
        for _ in range(3):
            c.sim.step()
        rt.launcher.kill(1)  # robots 3, 4, 5
        c.sim.step()  # they do not answer: they follow their last plans
        assert rt.restarts == 1 and not ({3, 4, 5} & c.sim.solver.started)
        no_leaks.extend(rt.launcher.pids())
        before = {r.rid: r.mean.copy() for r in c.sim.robots}
        for _ in range(3):
            c.sim.step()
        stats = rt.stats()
    finally:
        c.sim.close()
    assert {3, 4, 5} <= c.sim.solver.started  # answering again, re-initialised
    assert all(not np.array_equal(before[r.rid], r.mean) for r in c.sim.robots)
    assert stats["robots"][4]["steps"] == 3  # the new process's counters
    assert stats["robots"][0]["steps"] == 7


@pytest.mark.slow
def test_soak_50_robots_1000_timesteps(no_leaks):
    """50 robots in 7 processes for 1,000 timesteps in exact mode (no deadline: a loaded
    machine makes timesteps slower, never different): nothing leaks (processes, sockets),
    every block is used in its own pass, and a timestep does not get slower as the run
    goes on."""
    import os

    from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig

    steps = int(os.environ.get("GBP_SOAK_STEPS", "1000"))
    cfg = PlannerConfig.gbpplanner_circle(
        horizon=4.0, internal_iterations=5, external_iterations=5, r_comms=10.0, seed=1
    )
    sim = NetworkedSimulator(
        cfg, capacity=50, options=RuntimeOptions(nodes_per_process=8)
    )
    ang = np.linspace(0.0, 2 * np.pi, 50, endpoint=False)
    for t in ang:  # 50 robots 7.5 m apart on a circle, each to the antipode
        p = 60.0 * np.array([np.cos(t), np.sin(t)])
        sim.spawn(p, -p)
    try:
        no_leaks.extend(sim.solver.start(sim).launcher.pids())
        for _ in range(steps):
            sim.step()
        stats = sim.solver.runtime.stats()
    finally:
        sim.close()
    t = totals(stats)
    assert t["sent"] == sim.solver.expected_blocks > 0
    assert t["received"] == t["fresh"] == t["sent"] and t["missed"] == t["timeouts"] == 0
    secs = np.asarray(sim.solver.step_seconds)
    n = max(steps // 10, 1)
    assert np.median(secs[-n:]) < 2.0 * np.median(secs[:n]) + 0.05


@pytest.mark.slow
def test_workers_started_by_hand_join_the_coordinator(no_leaks, monkeypatch):
    """``launch=False`` (robots on other machines): the coordinator prints the worker
    commands and waits; workers started from them (here: on loopback) join and plan."""
    from gbp_gtsam.runtime import network as coordinator

    started = []
    printed = coordinator.ZenohRuntime.instructions

    def start_by_hand(self):
        text = printed(self)
        la = coordinator.Launcher(self.spec, self.endpoint, "tcp/127.0.0.1:0", self.dir)
        for w in range(self.n_workers):
            la.start(w)
        started.append(la)
        return text

    monkeypatch.setattr(coordinator.ZenohRuntime, "instructions", start_by_hand)
    a = runner("circle", 4, PerRobotSimulator)
    c = networked("circle", 4, nodes_per_process=2, launch=False)
    try:
        c.sim.solver.start(c.sim)
        no_leaks.extend(started[0].pids())
        lockstep([a, c], 3, lambda rs, i: None)
    finally:
        c.sim.close()
        started[0].stop()
    assert max_mean_gap(a, c) == 0.0


def _stall(pid):
    """Stop a worker process (SIGSTOP): alive, silent, its robots send nothing."""
    import os
    import signal

    os.kill(pid, signal.SIGSTOP)


def _resume(pid):
    import os
    import signal

    try:
        os.kill(pid, signal.SIGCONT)
    except ProcessLookupError:
        pass


def test_stalled_neighbour_without_faults_fails_the_run_naming_it(no_leaks):
    """Exact mode (no faults): a neighbour whose process stalls is waited for, never
    replaced by its stale message; past the hard limit the run stops with a
    RoundTimeoutError naming robot, timestep, pass and missing senders, and the
    ScenarioRunner keeps every timestep before it."""
    from gbp_gtsam.runtime.network import RoundTimeoutError

    c = networked("circle", 8, nodes_per_process=4, hard_limit=1.5, step_timeout=30.0)
    pid = None
    try:
        rt = c.sim.solver.start(c.sim)
        no_leaks.extend(rt.launcher.pids())
        c.spawn_due()
        c.sim.step()  # timestep 0 exact
        kept = [list(r.mean.ravel()) for r in c.sim.robots]
        pid = rt.launcher.procs[1].pid  # robots 4..7
        _stall(pid)
        c.run(3)  # the runner stops at the failing timestep, as for a diverged run
        err = c.sim.solver.failure
        assert isinstance(err, RoundTimeoutError)
        assert c.outcome == "diverged" and c.error == str(err)  # (run_scenario_on: "failed")
        assert err.step == 1 and err.rid in range(4) and err.waited >= 1.5
        assert err.missing and set(err.missing) <= set(range(4, 8))
        assert f"robot {err.rid}, timestep 1, external pass {err.pass_}" in str(err)
        assert str(list(err.missing)) in str(err)
        # nothing of the failed timestep was applied: timestep 0 is what is kept
        assert c.sim.step_index == 1 and len(c.sim.solver.step_seconds) == 1
        assert [list(r.mean.ravel()) for r in c.sim.robots] == kept
    finally:
        if pid is not None:
            _resume(pid)
        c.sim.close()
    assert (rt.dir / "worker1.0.log").exists()  # a failed run keeps the workers' logs
    _remove_logs(str(err))


def _remove_logs(message):
    """Remove the worker logs a failed run kept (named in its error)."""
    import re
    import shutil

    found = re.search(r"logs in (\S+?)\)", message)
    assert found, message
    shutil.rmtree(found.group(1))


def test_stalled_neighbour_in_deadline_mode_without_faults_is_flagged(no_leaks):
    """Deadline mode without injected faults: a round that times out is counted and the
    run is flagged in its results (metrics.json's runtime block)."""
    import threading

    from gbp_gtsam.runtime.scenario import runtime_block

    opt = RuntimeOptions(nodes_per_process=4, round_timeout=0.1)
    c = networked("circle", 8, nodes_per_process=4, round_timeout=0.1)
    pid = None
    try:
        rt = c.sim.solver.start(c.sim)
        no_leaks.extend(rt.launcher.pids())
        c.spawn_due()
        c.sim.step()
        pid = rt.launcher.procs[1].pid
        _stall(pid)
        threading.Timer(1.5, _resume, (pid,)).start()
        c.sim.step()  # completes once worker 1 resumes; worker 0's robots went on stale
        stats = rt.stats()
    finally:
        if pid is not None:
            _resume(pid)
        c.sim.close()
    t = totals(stats)
    assert t["timeouts"] > 0 and t["missed"] > 0
    assert t["fresh"] + t["late"] + t["missed"] == t["sent"] == c.sim.solver.expected_blocks
    block = runtime_block(opt, stats, c.sim.solver.expected_blocks, None)
    assert block["flagged"] and block["flags"] == ["round_timeout_without_faults"]
    assert block["round_timeouts"] == t["timeouts"] and block["mode"] == "deadline"
    assert sum(r["round_timeouts"] for r in block["per_robot"].values()) == t["timeouts"]


def test_loss_counts_add_up_in_metrics_json(tmp_path, no_leaks):
    """With injected loss (deadline mode) the run completes, unflagged, and metrics.json's
    runtime block holds the per-robot and total counts, which add up."""
    import json

    from gbp_gtsam.runtime.scenario import run_scenario_on
    from gbp_gtsam.scenarios.config.scenario import load_scenario

    sc = load_scenario("circle").replace(robots__count=8)
    opt = RuntimeOptions(nodes_per_process=4, round_timeout=0.1,
                         faults=Faults(LinkFaults(loss=0.25), seed=2))
    out = tmp_path / "run"
    m = run_scenario_on("zenoh", sc, out, options=opt, steps=4, plots=False, gif=False,
                        progress=False)
    written = json.loads((out / "metrics.json").read_text())
    rt = json.loads((out / "runtime.json").read_text())
    b = written["runtime"]
    assert b == m.runtime and written["outcome"] == "completed"
    assert b["mode"] == "deadline" and b["faults_injected"] and not b["flagged"]
    n = b["blocks"]
    assert n["sent"] == b["expected_blocks"] == rt["expected_blocks"] > 0
    assert n["sent"] - n["lost"] == n["received"] and n["lost"] > 0
    assert n["fresh"] + n["late"] + n["missed"] == n["sent"]  # one outcome per expected block
    assert b["round_timeouts"] > 0 and n["missed"] > 0
    per = b["per_robot"]
    assert set(per) == set(rt["counters"]) and len(per) == 8
    for k in ("fresh", "late", "missed"):
        assert sum(r[k] for r in per.values()) == n[k]
        assert all(per[rid][k] == rt["counters"][rid][k] for rid in per)
    marker = json.loads((out / "run_complete.json").read_text())
    assert marker["outcome"] == "completed" and "metrics.json" in marker["files"]


def test_failed_run_is_written_as_failed_with_its_error(tmp_path, no_leaks, monkeypatch):
    """run_scenario_on: an exact run whose neighbour stalls past the hard limit writes the
    timesteps before it, outcome "failed", the named error and the runtime block's flag."""
    import json
    import threading

    from gbp_gtsam.runtime.scenario import run_scenario_on
    from gbp_gtsam.scenarios.config.scenario import load_scenario

    plan = ZenohGBP.plan_robots

    def stalling(self, team, cmds, gone):
        if team.step_index == 1:  # timestep 1: worker 1 stops, resumes after the failure
            pid = self.runtime.launcher.procs[1].pid
            no_leaks.extend(self.runtime.launcher.pids())
            _stall(pid)
            threading.Timer(4.0, _resume, (pid,)).start()
        return plan(self, team, cmds, gone)

    monkeypatch.setattr(ZenohGBP, "plan_robots", stalling)
    sc = load_scenario("circle").replace(robots__count=8)
    opt = RuntimeOptions(nodes_per_process=4, hard_limit=1.5, step_timeout=30.0)
    out = tmp_path / "run"
    m = run_scenario_on("zenoh", sc, out, options=opt, steps=3, plots=False, gif=False,
                        progress=False)
    written = json.loads((out / "metrics.json").read_text())
    marker = json.loads((out / "run_complete.json").read_text())
    assert m.outcome == written["outcome"] == marker["outcome"] == "failed"
    assert written["error"].startswith("robot ") and "timestep 1, external pass" in m.error
    assert written["steps"] == 1  # timestep 0 kept
    b = written["runtime"]
    assert b["mode"] == "exact" and b["flagged"] and "failed" in b["flags"]
    assert b["round_timeouts"] > 0 and marker["summary"] == written["summary"]
    assert "FLAGGED by the runtime" in written["summary"]
    _remove_logs(m.error)
