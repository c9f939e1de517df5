"""The committed sweep folders under docs/results/ resume, and their reports regenerate
byte for byte.

Only ``manifest.json`` and ``results.csv`` of those sweeps are committed (not
``cases/*.json``), so the case records are rebuilt from them: each case of the manifest with
its status, and as its result the scalar fields of its ``results.csv`` row (nested keys
split at ".", empty cells None). That is all the communication-failure report reads, so
resuming the experiment with the command that made the folder (no case runs) writes the
committed report files again; Table I also needs the per-robot lists the CSV leaves out, so
its folder is only resumed.
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path
from typing import Any

import pytest

from gbp_gtsam.scenarios.studies import BASE_COLUMNS, Case, run_experiment

RESULTS = Path(__file__).parents[3] / "docs" / "results"

#: runs per setting of the 300-robot sweep committed with the exit rule (docs/results/README.md)
SEEDS_300 = 3

#: folder -> (experiment, the options it was run with: docs/results/README.md)
FOLDERS = {
    "table1": ("table1", {"full": True}),
    "comms_failure": ("comms-failure", {"robots": 300, "duration": 200.0, "seeds": SEEDS_300}),
    "comms_failure_600": ("comms-failure", {"robots": 600, "duration": 350.0, "seeds": 5}),
}

REPORT = ["comms_failure.md", "comms_failure_runs.csv", "comms_failure_means.csv",
          "results.csv"]


def _scalar_keys(d: dict[str, Any], prefix: str = "") -> set[str]:
    keys: set[str] = set()
    for k, v in d.items():
        keys |= _scalar_keys(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k}
    return keys


def _value(s: str) -> Any:
    if s in ("True", "False"):
        return s == "True"
    if re.fullmatch(r"-?\d+", s):
        return int(s)
    try:
        return float(s)
    except ValueError:
        return s


def _result(row: dict[str, str], params: dict[str, Any]) -> dict[str, Any]:
    """The result fields of a results.csv row (not a base column, not a case param)."""
    res: dict[str, Any] = {}
    skip = set(BASE_COLUMNS) | _scalar_keys(params)
    for col, s in row.items():
        if col in skip:
            continue
        *parents, key = col.removeprefix("result.").split(".")
        if s == "" and parents:
            continue
        d = res
        for p in parents:
            d = d.setdefault(p, {})
        d[key] = None if s == "" else _value(s)
    if "flagged" in res:
        res["flagged"].setdefault("robots", [])
    return res


def _rebuild(src: Path, dst: Path) -> dict[str, Any]:
    """Write ``dst/cases/*.json`` from ``src``'s manifest and CSV; return the manifest."""
    manifest = json.loads((src / "manifest.json").read_text(encoding="utf-8"))
    with open(src / "results.csv", newline="", encoding="utf-8") as f:
        rows = {r["case_id"]: r for r in csv.DictReader(f)}
    (dst / "cases").mkdir(parents=True)
    for entry in manifest["cases"]:
        case = Case(entry["name"], entry["params"], entry["seed"])
        assert case.id == entry["id"]  # the ids of committed cases are stable
        row = rows[case.id]
        stamp = "2026-01-01T00:00:00.000+00:00"
        rec = {
            "case_id": case.id, "case": case.to_dict(), "status": entry["status"],
            "result": _result(row, entry["params"]), "error": None, "attempts": 1,
            "fn": manifest["fn"],
            "timing": {"started": stamp, "finished": stamp, "duration_s": float(row["duration_s"])},
        }
        (dst / "cases" / f"{case.id}.json").write_text(json.dumps(rec), encoding="utf-8")
    return manifest


@pytest.mark.parametrize("folder", sorted(FOLDERS))
def test_committed_sweeps_resume_and_their_reports_regenerate(folder, tmp_path):
    name, options = FOLDERS[folder]
    manifest = _rebuild(RESULTS / folder, tmp_path)
    # the pre-0.2 module path, or today's (the 300-robot sweep, rerun with the exit rule)
    assert manifest["fn"] in ("gbp_gtsam.experiments:run_case",
                              "gbp_gtsam.scenarios.studies.cases:run_case")
    rep = run_experiment(name, tmp_path, executor="serial", progress=False, **options)
    assert rep["ran"] == 0 and len(rep["records"]) == manifest["total"]
    assert rep["flagged"] == manifest["counts"].get("flagged", 0) and rep["failed"] == 0
    written = json.loads((tmp_path / "manifest.json").read_text(encoding="utf-8"))
    assert [c["id"] for c in written["cases"]] == [c["id"] for c in manifest["cases"]]
    assert written["counts"] == manifest["counts"]
    if name == "comms-failure":
        for f in REPORT:
            assert (tmp_path / f).read_bytes() == (RESULTS / folder / f).read_bytes(), f
        for f in ("comms_failure_collisions.png", "comms_failure_ppd.png"):
            assert (tmp_path / f).stat().st_size > 0
