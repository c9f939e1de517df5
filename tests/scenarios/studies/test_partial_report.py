"""docs/results/partial_report.py: an experiment's report from the runs a sweep has
finished, checked against the report the experiment itself writes at the end of a sweep."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

from gbp_gtsam import cli
from gbp_gtsam.scenarios.studies import EXPERIMENTS
from gbp_gtsam.scenarios.studies.comms_failure import CommsFailure

SCRIPT = Path(__file__).resolve().parents[3] / "docs" / "results" / "partial_report.py"
REPORT = ["comms_failure.md", "comms_failure_runs.csv", "comms_failure_means.csv"]


def _partial(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), "comms-failure", *args],
                          capture_output=True, text=True, timeout=300, check=False)


def test_partial_report_equals_the_experiment_s_and_counts_what_is_missing(
    tmp_path, monkeypatch, capsys
):
    tiny = dataclasses.replace(CommsFailure(), gammas=(0.0, 0.5), robots=2, duration=1.5, runs=2)
    monkeypatch.setitem(EXPERIMENTS, "comms-failure", tiny)
    out = tmp_path / "sweep"
    assert cli.main(["experiment", "comms-failure", "--out", str(out), "--no-progress",
                     "--executor", "serial"]) == 0
    capsys.readouterr()
    # every case finished: the same files, byte for byte, as the experiment's own report
    done = _partial(str(out), str(tmp_path / "all"))
    assert done.returncode == 0, done.stderr
    for f in REPORT:
        assert (tmp_path / "all" / f).read_bytes() == (out / f).read_bytes(), f
    assert "8 finished runs" in done.stdout
    # a run that did not finish (its record gone, as in a stopped sweep) and a failed one
    recs = {json.loads(p.read_text())["case"]["name"]: p for p in (out / "cases").glob("*.json")}
    recs["comms-pt-g0.50-s1"].unlink()
    failed = json.loads(recs["comms-wt-g0.00-s1"].read_text())
    failed["status"] = "failed"
    recs["comms-wt-g0.00-s1"].write_text(json.dumps(failed))
    part = _partial(str(out), str(tmp_path / "part"))
    assert part.returncode == 0, part.stderr
    assert "6 finished runs" in part.stdout
    assert "  1  duration=1.5, mode=pt, planner=sp, planning__comms_failure=0.5" in part.stdout
    rows = (tmp_path / "part" / "comms_failure_runs.csv").read_text().splitlines()
    assert len(rows) == 1 + 6
    # --seeds keeps seeds 0 .. N - 1 only
    one = _partial(str(out), str(tmp_path / "one"), "--seeds", "1")
    assert "4 finished runs" in one.stdout
    empty = tmp_path / "empty"
    (empty / "cases").mkdir(parents=True)
    none = _partial(str(empty), str(tmp_path / "none"))
    assert none.returncode != 0 and "no finished record" in none.stderr
    assert not (tmp_path / "none").exists()
