"""Running scenarios end to end: CLI, result files, WT vs PT, spawning, determinism."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from gbp_gtsam.cli import EXIT_NOT_ARRIVED, main
from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import ScenarioRunner, run_scenario


def test_cli_run_writes_every_result_file(tmp_path, capsys):
    out = tmp_path / "junction"
    code = main(
        ["run", "junction", "--robots", "3", "--duration", "5", "--out", str(out), "--no-progress"]
    )
    assert code == EXIT_NOT_ARRIVED  # 5 s: the robots are on their way
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["robots"] == 3 and summary["mode"] == "pt" and summary["planner"] == "sp"
    metrics = json.loads((out / "metrics.json").read_text())
    for key in (
        "inter_robot_collisions",
        "environment_collisions",
        "ppd_rmse",
        "ppd_magics",
        "makespan",
        "travel_times",
        "path_lengths",
        "versions",
        "seed",
        "config",
    ):
        assert key in metrics
    assert "scenario_config" not in metrics and "planner_config" not in metrics  # one block
    assert metrics["config"]["robots"]["count"] == 3
    assert metrics["config"]["planning"]["horizon"] == 5.0
    assert set(metrics["config"]) >= {"seed", "mode", "map", "robots", "planning", "tracking"}
    with open(out / "trajectories.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {int(r["robot"]) for r in rows} == {0, 1, 2}
    paths = json.loads((out / "paths.json").read_text())
    assert len(paths) == 3 and all(len(p["path"]) >= 2 for p in paths)
    assert (out / "trajectories.png").stat().st_size > 5000
    assert (out / "run.gif").stat().st_size > 5000


def test_cli_rejects_a_malformed_scenario_naming_file_and_key(tmp_path, capsys):
    bad = tmp_path / "mine.toml"
    bad.write_text(
        'name = "mine"\n[map]\nbounds = [-10.0, 10.0, -10.0, 10.0]\n[planning]\nhorizn = 3.0\n',
        encoding="utf-8",
    )
    assert main(["run", str(bad), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "mine.toml" in err and "planning.horizn" in err
    assert not (tmp_path / "o").exists()  # nothing ran


def test_cli_rejects_out_of_range_options(tmp_path, capsys):
    assert (
        main(["run", "junction", "--comms-failure", "1.5", "--no-progress", "--out", str(tmp_path)])
        == 2
    )
    assert "planning.comms_failure = 1.5" in capsys.readouterr().err


def test_cli_lists_the_shipped_scenarios(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "junction" in out and "complex" in out and "comms_failure" in out


def test_path_tracking_reduces_path_deviation():
    """The paper's claim (Table I, solo): PT follows the global path closer than WT."""
    base = load_scenario("junction_solo")
    wt = run_scenario(base.replace(mode="wt"), progress=False)
    pt = run_scenario(base.replace(mode="pt"), progress=False)
    for m in (wt, pt):
        assert m.robots_arrived == 1
        assert m.inter_robot_collisions == 0 and m.environment_collisions == 0
    assert pt.ppd_rmse < 0.8 * wt.ppd_rmse
    assert pt.ppd_magics < wt.ppd_magics


def test_spawns_wait_until_the_entry_is_free():
    s = load_scenario("junction").replace(robots__count=8, robots__spawn_rate=20.0)
    runner = ScenarioRunner(s)
    rec = runner.run(steps=30)
    # never two robots closer than their bounding circles at any time
    pos = rec.positions
    for t in range(pos.shape[0]):
        p = pos[t][~np.isnan(pos[t, :, 0])]
        if len(p) > 1:
            d = np.linalg.norm(p[:, None] - p[None], axis=2)[np.triu_indices(len(p), 1)]
            assert d.min() > 2 * s.robots.radius
    assert len(rec.paths) + len(runner.pending) == 8
    delays = [s.spawned_at - s.due for s in runner.spawns.spawned.values()]
    assert min(delays) >= -1e-9
    assert max(delays) > 0.05  # the rate outran the four entries: some robots waited


def test_runs_are_deterministic_per_seed():
    s = load_scenario("comms_failure").replace(robots__count=4, duration=4.0)
    a = ScenarioRunner(s).run()
    b = ScenarioRunner(s).run()
    c = ScenarioRunner(s.replace(seed=5)).run()
    np.testing.assert_array_equal(a.positions, b.positions)
    assert a.positions.shape != c.positions.shape or not np.array_equal(
        np.nan_to_num(a.positions), np.nan_to_num(c.positions)
    )


def test_local_mode_circle_swaps_without_collisions():
    s = load_scenario("circle").replace(robots__count=4, robots__circle_radius=8.0, duration=30.0)
    m = run_scenario(s, progress=False)
    assert m.robots_arrived == 4
    assert m.inter_robot_collisions == 0


@pytest.mark.slow
def test_complex_collaborative_structured_planner_is_collision_free():
    s = load_scenario("complex").replace(robots__count=6, duration=60.0)
    m = run_scenario(s, progress=False)
    assert m.environment_collisions == 0
    assert m.inter_robot_collisions == 0
