"""How a run ends and what it leaves (issue 13): the results folder (refused before the run,
stale files removed, the completion marker, Ctrl-C), the outcome and its counts, reasons
and exit codes, metrics.json without float noise and the PNG's title.

Runs are tiny (two robots a few metres from their goals, ``support.near``); the CLI runs
in-process unless a signal is the point (Ctrl-C).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys

import numpy as np
import pytest
from support.near import near_scenario, run_near
from support.records import still_record

from gbp_gtsam.cli import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    EXIT_NOT_ARRIVED,
    EXIT_OK,
)
from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import (
    MARKER,
    OutputError,
    prepare_output,
    run_scenario,
    stall_warnings,
)
from gbp_gtsam.scenarios.runs.metrics import compute_run_metrics
from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig
from gbp_gtsam.scenarios.world import Map, ThinWallError

# ------------------------------------------------------------------------ results folder


def test_out_naming_an_existing_file_is_refused_before_the_run(tmp_path, capsys, monkeypatch):
    from gbp_gtsam.scenarios.runs import runner as runmod

    ran = []
    monkeypatch.setattr(runmod.ScenarioRunner, "run", lambda *a, **k: ran.append(1))
    target = tmp_path / "taken"
    target.write_text("mine")
    assert run_near(tmp_path, target) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "is an existing file" in err and str(target) in err and "Traceback" not in err
    assert target.read_text() == "mine" and not ran  # nothing ran, nothing touched
    assert run_near(tmp_path, target / "sub") == EXIT_BAD_INPUT  # under a file
    assert "cannot be created" in capsys.readouterr().err and not ran


def test_unwritable_output_paths_are_refused(tmp_path):
    with pytest.raises(OutputError, match="cannot be created|not writable"):
        prepare_output("/proc/gbp_gtsam_results")  # a read-only file system
    if os.geteuid() != 0:  # root writes anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o555)
        with pytest.raises(OutputError, match="not writable"):
            prepare_output(locked)


def test_rerun_removes_stale_results_keeps_user_files_and_marks_completion(tmp_path):
    out = tmp_path / "out"
    assert run_near(tmp_path, out, "--no-gif") == EXIT_OK
    assert (out / MARKER).exists()
    (out / "run.gif").write_bytes(b"GIF89a")  # as an earlier run with a GIF left it
    (out / "notes.txt").write_text("my notes")
    (out / ".partial-old").mkdir()  # left behind by a killed run
    assert run_near(tmp_path, out, "--no-gif") == EXIT_OK
    assert not (out / "run.gif").exists()  # would be the old run's picture
    assert (out / "notes.txt").read_text() == "my notes"
    assert not list(out.glob(".partial-*"))
    marker = json.loads((out / MARKER).read_text())
    assert marker["outcome"] == "completed" and "run.gif" not in marker["files"]
    assert sorted(marker["files"]) == sorted(p.name for p in out.iterdir() if p.name not in
                                              (MARKER, "notes.txt"))


def test_an_interrupted_write_leaves_no_marker(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    assert run_near(tmp_path, out, "--no-gif") == EXIT_OK
    from gbp_gtsam import viz

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(viz, "plot_run", boom)
    assert run_near(tmp_path, out, "--no-gif") == EXIT_INTERRUPTED
    assert "incomplete" in capsys.readouterr().err
    assert not (out / MARKER).exists()  # the folder does not claim to be complete
    assert not list(out.glob(".partial-*"))


def test_ctrl_c_keeps_the_run_so_far_marked_interrupted(tmp_path, monkeypatch, capsys):
    from gbp_gtsam.scenarios.simulation.simulator import Simulator

    step = Simulator.step

    def interrupted(self):
        if self.step_index == 7:
            raise KeyboardInterrupt
        step(self)

    monkeypatch.setattr(Simulator, "step", interrupted)
    out = tmp_path / "out"
    assert run_near(tmp_path, out, "--no-gif") == EXIT_INTERRUPTED
    m = json.loads((out / "metrics.json").read_text())
    assert m["outcome"] == "interrupted" and m["steps"] == 7 and "Ctrl-C" in m["error"]
    rows = np.loadtxt(out / "trajectories.csv", delimiter=",", skiprows=1)
    assert rows[:, 0].max() == pytest.approx(0.7) and len(rows) == 2 * 8  # whole timesteps
    assert json.loads((out / MARKER).read_text())["outcome"] == "interrupted"
    assert "INTERRUPTED" in capsys.readouterr().err


def test_library_runs_let_the_interrupt_through(tmp_path, monkeypatch):
    """Only the CLI keeps an interrupted run; a sweep's worker must not record half a case."""
    from gbp_gtsam.scenarios.simulation.simulator import Simulator

    def interrupted(self):
        raise KeyboardInterrupt

    monkeypatch.setattr(Simulator, "step", interrupted)
    sc = load_scenario(near_scenario(tmp_path))
    with pytest.raises(KeyboardInterrupt):
        run_scenario(sc, None, progress=False)
    m = run_scenario(sc, None, progress=False, keep_interrupted=True)
    assert m.outcome == "interrupted" and m.steps == 0


def test_sigint_of_a_cli_run_saves_it_and_exits_130(tmp_path):
    out = tmp_path / "out"
    # robot 1 arrives after about 10 s (100 steps of 200); a progress line every 10 %
    proc = subprocess.Popen(
        [sys.executable, "-m", "gbp_gtsam", "run", near_scenario(tmp_path, 20.0, 19.0), "--out",
         str(out), "--no-gif"],
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        # a suite started as a background job (`cmd &`, nohup) passes SIGINT on ignored, and
        # Python keeps an ignored SIGINT ignored: give the child the default, as a terminal does
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    line = proc.stderr.readline()  # the first progress line: the run is under way
    assert "(10 %)" in line, line
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == EXIT_INTERRUPTED, err
    assert "Traceback" not in err
    m = json.loads((out / "metrics.json").read_text())
    assert m["outcome"] == "interrupted" and 20 <= m["steps"] < 200


# -------------------------------------------------------------------------- run outcome


def test_arrivals_counts_summary_and_exit_codes(tmp_path, capsys):
    out = tmp_path / "ok"
    assert run_near(tmp_path, out, "--no-gif") == EXIT_OK
    m = json.loads((out / "metrics.json").read_text())
    assert m["all_arrived"] and m["robots_arrived"] == 2 and m["robots_not_arrived"] == 0
    for s, travel in zip(m["robot_status"], m["travel_times"], strict=True):
        # 5 m at 2 m/s from rest; arrival = within one radius: (5 - 1) m / 2 m/s = 2 s + ramp
        assert s["arrived"] and 2.0 < s["arrival_time"] < 4.0
        assert travel == s["arrival_time"]  # spawned at t = 0
    assert m["makespan"] == max(s["arrival_time"] for s in m["robot_status"])
    assert "2 of 2 robots arrived" in capsys.readouterr().err

    out = tmp_path / "late"  # robot 1's goal is 19 m away: not in 6 s at 2 m/s
    assert run_near(tmp_path, out, "--no-gif", goal_x=19.0) == EXIT_NOT_ARRIVED
    m = json.loads((out / "metrics.json").read_text())
    late = m["robot_status"][1]
    assert not late["arrived"] and late["arrival_time"] is None
    assert m["travel_times"][1] is None and m["time_present"][1] == pytest.approx(6.0)
    assert m["makespan"] is None  # not every robot arrived
    assert m["robots_arrived"] == 1 and m["robots_not_arrived"] == 1
    assert "1 of 2 robots arrived, 1 did not" in capsys.readouterr().err


def test_travel_times_and_makespan_count_arrivals_only():
    times = np.arange(11, dtype=float)
    pos = np.full((11, 2, 2), np.nan)
    pos[2:, 0] = 0.0
    pos[:, 1] = 1.0
    m = compute_run_metrics(pos, np.ones(2), times, arrival_times=[7.0, None])
    assert m.travel_times[0] == 5.0 and math.isnan(m.travel_times[1])
    assert math.isnan(m.makespan) and m.arrived == (True, False)
    assert m.time_present == (8.0, 10.0)
    m = compute_run_metrics(pos, np.ones(2), times, arrival_times=[7.0, 9.0])
    assert m.makespan == 9.0 and m.travel_times == (5.0, 9.0)
    none = compute_run_metrics(pos, np.ones(2), times, arrival_times=[None, None])
    assert none.to_dict()["makespan"] is None  # no robot arrived: no makespan


def test_head_on_deadlock_is_reported():
    T = 150  # 15 s
    still = np.zeros((T, 2, 2))
    still[:, 0] = [-2.4, 0.0]
    still[:, 1] = [2.4, 0.0]
    goals = [[20.0, 0.0], [-20.0, 0.0]]
    paths = [[[-20.0, 0], [20.0, 0]], [[20.0, 0], [-20.0, 0]]]
    cfg = PlannerConfig(mode="local")
    assert stall_warnings(still_record(still, goals, paths), [False, False], cfg) == [
        ["deadlocked"],
        ["deadlocked"],
    ]
    # side by side (neither in the other's way), or far apart: not a deadlock
    apart = still.copy()
    apart[:, 1] = [-2.4, 3.0]
    assert stall_warnings(still_record(apart, [[20, 0], [20, 3]], paths), [False, False], cfg) == [
        [],
        [],
    ]
    # still moving towards the goal (0.2 m/s): not a deadlock
    moving = still.copy()
    moving[:, 0, 0] += 0.02 * np.arange(T)
    moving[:, 1, 0] -= 0.02 * np.arange(T)
    assert stall_warnings(still_record(moving, goals, paths), [False, False], cfg) == [[], []]


def test_a_robot_driven_backwards_along_its_path_is_reported():
    T = 60
    track = np.zeros((T, 1, 2))
    track[:, 0, 0] = -0.1 * np.arange(T)  # its path goes +x: 5.9 m backwards
    cfg = PlannerConfig(mode="pt")
    rec = still_record(track, [[20.0, 0.0]], [[[0.0, 0.0], [20.0, 0.0]]])
    assert stall_warnings(rec, [False], cfg) == [["driven_backwards"]]
    track[:, 0, 0] = 0.1 * np.arange(T)  # forwards
    assert stall_warnings(still_record(track, [[20.0, 0.0]], [[[0.0, 0.0], [20.0, 0.0]]]), [False],
                          cfg) == [[]]
    assert stall_warnings(rec, [False], PlannerConfig(mode="local")) == [[]]  # no path to follow


@pytest.mark.slow
def test_real_head_on_pair_and_straight_path_through_a_wall():
    m = run_scenario(load_scenario("circle").replace(robots__count=2), None, progress=False)
    assert m.robots_deadlocked == 2 and m.robots_arrived == 0
    assert [s.reason for s in m.robot_status] == ["deadlocked"] * 2
    assert m.reasons["deadlocked"] == 2 and "2 deadlocked" in m.summary
    # a straight path through the corner's wall: on the junction as it was before its two-way
    # entries (dead ends as start and goal) the obstacle pushes the robot back along it; from
    # the two-way entries (since 2026-12-18) it holds the robot where it is
    sc = load_scenario("junction_solo").replace(mode="pt", planner="straight", seed=1,
                                                duration=20.0)
    before = sc.replace(robots__layout="dead-ends", robots__two_way=False, robots__arrive_tol=1.0,
                        robots__arrive_rule="goal")
    m = run_scenario(before, None, progress=False)
    assert m.robots_driven_backwards == 1 and "driven backwards" in m.summary
    assert m.robot_status[0].reason == "driven_backwards"
    m = run_scenario(sc, None, progress=False)
    assert m.robot_status[0].reason == "stalled" and "1 stalled" in m.summary


def test_a_wall_thinner_than_the_map_resolution_is_refused(tmp_path, capsys):
    world = Map.open((-10, 10, -10, 10), boxes=[(-1.0, -0.9, -5.0, 5.0)])
    with pytest.raises(ThinWallError, match=r"boxes\[0\] \(0.1 m thick\).*map.resolution = 0.25"):
        world.distance_field(0.25)
    world.distance_field(0.05)  # finer pixels hold it
    thin_poly = Map.open((-10, 10, -10, 10), polygons=[[(0, 0), (8, 0), (8, 0.1), (0, 0.1)]])
    with pytest.raises(ThinWallError, match=r"polygons\[0\]"):
        thin_poly.check_resolution(0.25)
    Map.open((-10, 10, -10, 10), polygons=[[(0, 0), (8, 0), (8, 3), (0, 3)]]).check_resolution(0.25)
    with pytest.raises(ThinWallError, match="tile walls"):
        Map.from_tiles(["┼"], tile_size=10.0, corridor_width=0.99).check_resolution(0.25)
    for name in ("junction", "complex", "circle_obstacles"):
        sc = load_scenario(name)
        sc.map.check_resolution(sc.map_spec.resolution)  # the shipped maps are fine
    code = run_near(tmp_path, tmp_path / "o", extra_map="boxes = [[2.0, 2.1, 3.0, 7.0]]")
    assert code == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "boxes[0]" in err and "thinner than map.resolution" in err and "Traceback" not in err


def test_steps_is_a_cap_not_a_duration(tmp_path):
    sc = load_scenario(near_scenario(tmp_path, duration=1.0, goal_x=19.0))
    m = run_scenario(sc, None, steps=100, progress=False)
    assert m.steps == 10 and m.simulated_s == 1.0  # the duration still ends it
    m = run_scenario(sc, None, steps=4, progress=False)
    assert m.steps == 4


# ---------------------------------------------------------------------------- outputs


def test_metrics_json_has_units_and_no_float_noise(tmp_path):
    out = tmp_path / "o"
    run_near(tmp_path, out, "--no-gif", duration=2.3, goal_x=19.0)
    text = (out / "metrics.json").read_text()
    m = json.loads(text)
    # 23 additions of 0.1 s make 2.3000000000000003 s
    assert m["simulated_s"] == 2.3 and m["time_present"] == [2.3, 2.3]
    assert "9999999" not in text and "0000001" not in text
    assert m["units"]["path_lengths, ppd_rmse*"] == "m"
    assert "s" == m["units"]["simulated_s, makespan, travel_times, time_present, "
                             "robot_status.arrival_time"]


def test_png_title_and_legend_say_how_the_run_ended(tmp_path, monkeypatch):
    from gbp_gtsam import viz

    seen = {}
    orig = viz.plot_run

    def spy(world, rec, path, title="", status=None):
        import matplotlib.pyplot as plt

        captured = {}
        save = plt.Figure.savefig

        def grab(fig, *a, **k):
            leg = fig.axes[0].get_legend()
            captured["legend"] = [t.get_text() for t in leg.get_texts()]
            captured["heading"] = leg.get_title().get_text()
            return save(fig, *a, **k)

        monkeypatch.setattr(plt.Figure, "savefig", grab)
        orig(world, rec, path, title=title, status=status)
        seen.update(captured, title=title)

    monkeypatch.setattr(viz, "plot_run", spy)
    run_near(tmp_path, tmp_path / "o", "--no-gif", goal_x=19.0)
    assert "1/2 arrived" in seen["title"]
    assert seen["heading"] == "2 robots: 1 arrived, 1 not, 0 flagged"
    assert {"global path", "start", "goal", "not arrived: last position (1)"} <= set(
        seen["legend"]
    )
