"""Signals (issue 25): real processes get SIGTERM, SIGHUP or SIGKILL in the middle of a run.

* ``gbp-gtsam run`` treats SIGTERM and SIGHUP as Ctrl-C, in-process and on the Zenoh
  runtime: every whole timestep so far is saved with outcome "interrupted", exit 130,
  and no process of the run is left;
* a Zenoh coordinator killed outright (SIGKILL, or SIGTERM without the CLI's handler)
  takes its worker processes along within seconds.

The runs are the two-robot ``support.near`` scenario stretched to 200 timesteps (robot 1
drives 19 m), so that the signal lands mid-run: after the first progress line (10 %).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from support.near import near_scenario
from support.processes import descendants, kill_all, survivors

from gbp_gtsam.cli import EXIT_FLAGGED, EXIT_INTERRUPTED, EXIT_NOT_ARRIVED, main
from gbp_gtsam.scenarios.runs import MARKER

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

DT = 0.1  # the near scenario's timestep (s)


def _start_run(tmp_path: Path, out: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "gbp_gtsam", "run", near_scenario(tmp_path, 20.0, 19.0),
         "--out", str(out), "--no-gif", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def _under_way(proc: subprocess.Popen[str]) -> int:
    """Wait for the run's first progress line ("k/200 (10 %)"); the timestep it names."""
    assert proc.stderr is not None
    while True:
        line = proc.stderr.readline()
        assert line, f"the run ended before its first progress line (exit {proc.poll()})"
        if "(10 %)" in line:
            return int(line.split("/")[0].split()[-1])


def _check_interrupted(out: Path, at_least: int, cause: str) -> None:
    """``out`` holds one complete interrupted run with every timestep 0 .. steps (at least
    ``at_least``), whole: every robot present then has its row at each."""
    m = json.loads((out / "metrics.json").read_text())
    assert m["outcome"] == "interrupted" and f"interrupted ({cause})" in m["error"], m["error"]
    steps = m["steps"]
    assert at_least <= steps < 200
    rows = np.loadtxt(out / "trajectories.csv", delimiter=",", skiprows=1)
    times = np.unique(rows[:, 0])
    np.testing.assert_allclose(times, DT * np.arange(steps + 1), atol=1e-9)
    robot1 = rows[rows[:, 1] == 1, 0]  # it drives 19 m: present at every timestep
    np.testing.assert_allclose(np.sort(robot1), times, atol=1e-9)
    assert json.loads((out / MARKER).read_text())["outcome"] == "interrupted"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_sigterm_and_sighup_save_a_run_as_ctrl_c_does(tmp_path, sig):
    out = tmp_path / "out"
    proc = _start_run(tmp_path, out)
    try:
        seen = _under_way(proc)
        family = descendants(proc.pid)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == EXIT_INTERRUPTED, err
    assert "Traceback" not in err
    _check_interrupted(out, seen, sig.name)
    assert not survivors(family, 5.0)


def test_sigterm_of_a_zenoh_run_saves_it_and_stops_every_worker(tmp_path):
    pytest.importorskip("zenoh")
    out = tmp_path / "out"
    proc = _start_run(tmp_path, out, "--runtime", "zenoh", "--nodes-per-process", "1")
    family: set[int] = set()
    try:
        seen = _under_way(proc)
        family = descendants(proc.pid)
        assert len(family) >= 2  # a worker process per robot
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=90)
        assert proc.returncode == EXIT_INTERRUPTED, err
        assert "Traceback" not in err
        _check_interrupted(out, seen, "SIGTERM")
        assert json.loads((out / "runtime.json").read_text())["workers"] == 2
        assert not survivors(family, 5.0)
    finally:
        proc.kill()
        kill_all(family)


def test_sigkill_of_a_zenoh_run_takes_its_workers_along(tmp_path):
    """``kill -9`` of ``gbp-gtsam run --runtime zenoh`` mid-run: its workers (in sessions of
    their own, so no process-group kill reaches them) end within seconds all the same."""
    pytest.importorskip("zenoh")
    proc = _start_run(tmp_path, tmp_path / "out", "--runtime", "zenoh",
                      "--nodes-per-process", "1")
    family: set[int] = set()
    try:
        _under_way(proc)
        family = descendants(proc.pid)
        assert len(family) >= 2
        proc.kill()
        proc.wait(timeout=30)
        left = survivors(family, 5.0)
        assert not left, f"workers {sorted(left)} outlived their coordinator"
    finally:
        proc.kill()
        kill_all(family)


COORDINATOR = """
import time
import numpy as np
from gbp_gtsam.runtime.network import networked_simulator
from gbp_gtsam.runtime.options import RuntimeOptions
from gbp_gtsam.scenarios.planning.config import PlannerConfig

cfg = PlannerConfig.gbpplanner_circle(horizon=4.0, internal_iterations=5,
                                      external_iterations=5, r_comms=10.0, seed=1)
sim = networked_simulator(cfg, capacity=2, options=RuntimeOptions(nodes_per_process=1))
sim.spawn(np.array([0.0, 0.0]), np.array([20.0, 0.0]))
sim.spawn(np.array([0.0, 5.0]), np.array([20.0, 5.0]))
sim.step()  # the workers are up and have planned a timestep
print("ready", flush=True)
time.sleep(600)
"""


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_a_killed_zenoh_coordinator_takes_its_workers_along(tmp_path, sig):
    """No cleanup runs in the coordinator (SIGKILL; SIGTERM's default action in a library
    process): the workers end anyway (PR_SET_PDEATHSIG), within seconds."""
    pytest.importorskip("zenoh")
    script = tmp_path / "coordinator.py"
    script.write_text(textwrap.dedent(COORDINATOR))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    family: set[int] = set()
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.strip() == "ready", proc.stderr.read() if proc.stderr else ""
        family = descendants(proc.pid)
        assert len(family) >= 2
        t0 = time.monotonic()
        proc.send_signal(sig)
        proc.wait(timeout=30)
        assert proc.returncode == -sig
        left = survivors(family, 5.0)
        assert not left, f"workers {sorted(left)} outlived their coordinator"
        assert time.monotonic() - t0 < 10.0
    finally:
        proc.kill()
        kill_all(family)


def test_a_long_injected_delay_does_not_hold_the_finished_run_and_ctrl_c_keeps_it(
    tmp_path, monkeypatch, capsys
):
    """``--faults '{"delay": 300}'``: no 300 s wait after the last step for the blocks still
    held back (they are counted sent, not received), and a Ctrl-C while the counters are
    read keeps the finished run (the counters flagged incomplete), issue 25."""
    pytest.importorskip("zenoh")
    from gbp_gtsam.runtime import network

    args = ["run", near_scenario(tmp_path), "--steps", "2", "--no-progress", "--no-gif",
            "--runtime", "zenoh", "--faults", '{"delay": 300}', "--round-timeout", "0.05"]
    t0 = time.monotonic()
    assert main([*args, "--out", str(tmp_path / "a")]) == EXIT_NOT_ARRIVED
    assert time.monotonic() - t0 < 120  # (the blocks' 300 s are not waited for)
    rt = json.loads((tmp_path / "a" / "runtime.json").read_text())
    sent = sum(c["sent"] for c in rt["counters"].values())
    assert sent > 0 and sum(c["received"] for c in rt["counters"].values()) == 0
    assert (tmp_path / "a" / MARKER).exists()

    sleep = time.sleep

    def ctrl_c_while_counting(s):
        if s > 0.1:  # the counters' grace for delayed blocks, after the last step
            raise KeyboardInterrupt
        sleep(s)

    monkeypatch.setattr(network.time, "sleep", ctrl_c_while_counting)
    out = tmp_path / "b"
    assert main([*args, "--out", str(out)]) == EXIT_FLAGGED  # counters incomplete
    capsys.readouterr()
    m = json.loads((out / "metrics.json").read_text())
    assert m["outcome"] == "completed" and m["steps"] == 2
    assert "counters_incomplete" in m["runtime"]["flags"]
    assert json.loads((out / MARKER).read_text())["outcome"] == "completed"


def test_a_worker_started_by_hand_stops_when_its_coordinator_falls_silent(tmp_path):
    """A worker on another machine (``--no-launch``) is no child of the coordinator: when
    nothing comes from it for start_timeout + step_timeout s, the worker stops (exit 3)."""
    pytest.importorskip("zenoh")
    import pickle

    from gbp_gtsam.runtime.options import RuntimeOptions

    opt = RuntimeOptions(start_timeout=1.0, step_timeout=2.0, hard_limit=1.0)
    spec = tmp_path / "run.pkl"
    spec.write_bytes(pickle.dumps({"config": None, "field": None, "run": 7, "K": 10,
                                   "options": opt, "workers": 1, "capacity": 1}))
    proc = subprocess.Popen(
        [sys.executable, "-m", "gbp_gtsam.runtime.worker", "--spec", str(spec), "--wid", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 3, err
    assert "nothing from the coordinator for over 3 s" in err


def test_signals_interrupt_raises_interrupted_inside_and_restores_the_handlers():
    import os

    from gbp_gtsam.scenarios.runs import Interrupted, signals_interrupt

    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        with pytest.raises(Interrupted) as caught, signals_interrupt():
            os.kill(os.getpid(), sig)
            time.sleep(5)  # (the handler runs at once: never reached)
        assert isinstance(caught.value, KeyboardInterrupt) and caught.value.signal == sig.name
    assert {s: signal.getsignal(s) for s in before} == before


def _first_case(proc: subprocess.Popen[str], out: Path, limit: float) -> set[int]:
    """Wait (at most ``limit`` s) for a sweep's first finished case in ``out``; the sweep's
    processes seen meanwhile."""
    family: set[int] = set()
    end = time.monotonic() + limit
    while not list((out / "cases").glob("*.json")):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < end, f"no case finished within {limit:g} s"
        family |= descendants(proc.pid)
        time.sleep(0.1)
    return family | descendants(proc.pid)


@pytest.mark.parametrize(
    "sig",
    # SIGHUP takes the same handler (runner.STOP_SIGNALS): its case is in the slow run only
    [signal.SIGTERM, pytest.param(signal.SIGHUP, marks=pytest.mark.slow)],
    ids=["SIGTERM", "SIGHUP"],
)
def test_sigterm_and_sighup_stop_a_sweep_as_ctrl_c_does(tmp_path, sig):
    """``gbp-gtsam experiment`` (two worker processes) sent SIGTERM or SIGHUP once its first
    case is finished: exit 130 naming the signal, the finished cases kept, the manifest of
    this attempt written (as after a Ctrl-C), and no worker left."""
    out = tmp_path / "sweep"
    proc = subprocess.Popen(
        [sys.executable, "-m", "gbp_gtsam", "experiment", "comms-failure", "--seeds", "1",
         "--robots", "2", "--duration", "5", "--workers", "2", "--no-progress",
         "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    family: set[int] = set()
    try:
        family |= _first_case(proc, out, 240.0)
        assert family, "the sweep ran no worker process"
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == EXIT_INTERRUPTED, err
        assert f"interrupted ({signal.Signals(sig).name})" in err and "Traceback" not in err
        done = list((out / "cases").glob("*.json"))
        assert 1 <= len(done) < 16  # of its 16 cases
        assert all(json.loads(p.read_text()) for p in done)  # whole files, not half-written
        assert (out / "manifest.json").exists()
        assert not survivors(family, 5.0)
    finally:
        proc.kill()
        kill_all(family)


SLOW_SWEEP = '''
import sys
import time

from gbp_gtsam.scenarios.runs import signals_interrupt
from gbp_gtsam.scenarios.studies.sweep import Case, run_sweep


def case_fn(case):
    if case.seed == 0:
        return {"x": 0.0}
    time.sleep(600)  # a case of minutes (a 1,200-robot run)
    return {"x": 1.0}


if __name__ == "__main__":
    with signals_interrupt():
        try:
            run_sweep([Case("quick", {}, 0), Case("long", {}, 1), Case("long", {}, 2)], case_fn,
                      sys.argv[1], workers=2, progress=False)
        except KeyboardInterrupt:
            sys.exit(130)
'''


def test_a_sweep_stopped_while_its_cases_run_for_minutes_stops_its_workers_at_once(tmp_path):
    """SIGTERM while two workers are in cases that would run for 10 minutes: the sweep
    ends within seconds and takes its workers along (they are not left to finish their
    cases, nor does the sweep wait for them), the finished case kept."""
    script = tmp_path / "slow_sweep.py"
    script.write_text(SLOW_SWEEP)
    out = tmp_path / "sweep"
    proc = subprocess.Popen([sys.executable, str(script), str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    family: set[int] = set()
    try:
        family |= _first_case(proc, out, 120.0)
        time.sleep(1.0)  # the second worker into its long case
        family |= descendants(proc.pid)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)  # not the 600 s of the running cases
        assert proc.returncode == 130, err
        assert not survivors(family, 5.0)
        assert len(list((out / "cases").glob("*.json"))) == 1
    finally:
        proc.kill()
        kill_all(family)
