"""Records as rows: results.csv and the text table."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from gbp_gtsam.scenarios.studies.sweep import Case, results_table, run_sweep

from . import sweep_cases


def test_csv_and_table(tmp_path):
    cases = sweep_cases.make_cases(3)
    cases[1] = Case("bad", {"fail": True, "scenario": "junction"}, seed=1)
    records = run_sweep(cases, sweep_cases.draw, tmp_path, executor="serial", progress=False)
    with open(tmp_path / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["name"] for r in rows] == ["c0", "bad", "c2"]
    assert rows[1]["status"] == "failed" and rows[1]["error"] == "ValueError"
    assert rows[0]["scenario"] == "junction" and rows[0]["nested.mean"]
    assert "draws" not in rows[0]  # lists are not scalar fields
    # params "scale" is absent, result "scale" has its own column; "seed" result would be prefixed
    header = list(rows[0])
    assert header[:6] == ["case_id", "name", "seed", "status", "error", "duration_s"]
    col = header.index("value")
    values = np.genfromtxt(tmp_path / "results.csv", delimiter=",", skip_header=1, usecols=col)
    assert values[0] == pytest.approx(records[0]["result"]["value"]) and np.isnan(values[1])
    table = results_table(records, ["name", "status", "value"])
    lines = table.splitlines()
    assert lines[0].split() == ["name", "status", "value"] and len(lines) == 5
    assert lines[3].split()[:2] == ["bad", "failed"]
    assert results_table(records).splitlines()[0].startswith("case_id")
    with pytest.raises(KeyError, match="unknown column 'nope'"):
        results_table(records, ["nope"])
