"""The results folder (gbp_gtsam.scenarios.runs.results): what is written is what is read
back, the pictures come from the artifact writers passed in."""

from __future__ import annotations

import json

import numpy as np

from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import (
    MARKER,
    RESULT_FILES,
    FinishedRun,
    ScenarioRunner,
    read_results,
    run_scenario,
)


def test_results_read_back_equal_what_was_written(tmp_path):
    sc = load_scenario("junction").replace(mode="pt", robots__count=6, robots__spawn_rate=4.0)
    report = run_scenario(sc, tmp_path, steps=15, progress=False)
    runner = ScenarioRunner(sc)
    rec = runner.run(steps=15)  # the same run again (deterministic per seed)
    got = read_results(tmp_path)
    assert got.complete and got.marker["outcome"] == report.outcome
    assert got.marker["files"] == ["flow.csv", "metrics.json", "paths.json", "trajectories.csv"]
    assert got.report.to_json() == report.to_json()
    assert got.metrics == json.loads(report.to_json())
    r = got.record
    np.testing.assert_allclose(r.times, rec.times, atol=5e-5)
    np.testing.assert_allclose(r.positions, rec.positions, atol=5e-7, equal_nan=True)
    np.testing.assert_allclose(r.velocities, rec.velocities, atol=5e-7, equal_nan=True)
    np.testing.assert_array_equal(r.starts, rec.starts)
    np.testing.assert_array_equal(r.goals, rec.goals)
    np.testing.assert_allclose(r.spawn_times, rec.spawn_times)
    for a, b in zip(r.paths, rec.paths, strict=True):
        np.testing.assert_allclose(a, b)
    np.testing.assert_array_equal(r.radii, rec.radii)


def test_artifact_writers_add_their_files_and_a_rerun_removes_stale_ones(tmp_path):
    seen = []

    def picture(folder, run):
        assert isinstance(run, FinishedRun) and run.flow is not None
        seen.append(run.report.scenario)
        (folder / "trajectories.png").write_bytes(b"png")

    sc = load_scenario("circle").replace(robots__count=2)
    run_scenario(sc, tmp_path, steps=3, progress=False, artifacts=[picture])
    assert seen == ["circle"] and (tmp_path / "trajectories.png").read_bytes() == b"png"
    assert "trajectories.png" in RESULT_FILES
    (tmp_path / "notes.txt").write_text("mine")
    run_scenario(sc, tmp_path, steps=3, progress=False)  # no pictures this time
    assert not (tmp_path / "trajectories.png").exists()  # stale: removed
    assert (tmp_path / "notes.txt").read_text() == "mine"  # not a result file: kept
    assert read_results(tmp_path).complete
    (tmp_path / MARKER).unlink()
    assert not read_results(tmp_path).complete
