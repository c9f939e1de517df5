"""The results folder: resuming reruns only the missing, corrupt or unfinished cases."""

from __future__ import annotations

import json

from gbp_gtsam.scenarios.studies.sweep import Case, load_results, run_sweep

from . import sweep_cases


def test_resume_reruns_only_missing_or_invalid(tmp_path):
    markers = tmp_path / "markers"
    markers.mkdir()
    cases = sweep_cases.make_cases(4, marker_dir=str(markers))
    out = tmp_path / "out"
    first = run_sweep(cases, sweep_cases.recording, out, executor="serial", progress=False)
    assert sorted(p.name.split(".")[0] for p in markers.iterdir()) == ["c0", "c1", "c2", "c3"]
    for p in markers.iterdir():
        p.unlink()
    (out / "cases" / f"{cases[1].id}.json").unlink()
    (out / "cases" / f"{cases[3].id}.json").write_text('{"truncated": ')  # corrupt
    again = run_sweep(cases, sweep_cases.recording, out, workers=2, progress=False)
    assert sorted(p.name.split(".")[0] for p in markers.iterdir()) == ["c1", "c3"]
    assert sweep_cases.results_of(again) == sweep_cases.results_of(first)
    for p in markers.iterdir():
        p.unlink()
    run_sweep(cases, sweep_cases.recording, out, progress=False)  # all done: nothing runs
    assert list(markers.iterdir()) == []
    manifest = json.loads((out / "manifest.json").read_text())
    assert [c["name"] for c in manifest["cases"]] == ["c0", "c1", "c2", "c3"]
    assert manifest["counts"] == {"ok": 4}
    assert not list((out / "cases").glob(".*tmp"))


def test_records_load_by_case_name_without_a_manifest(tmp_path):
    cases = [Case(n, {"sleep": 0.0}, seed=i) for i, n in enumerate(["b", "c", "a"])]
    records = run_sweep(cases, sweep_cases.draw, tmp_path, executor="serial", progress=False)
    assert load_results(tmp_path) == records  # the manifest's order
    (tmp_path / "manifest.json").unlink()
    (tmp_path / "cases" / "stray.json").write_text("[1, 2]")  # not a record: skipped
    assert [r["case"]["name"] for r in load_results(tmp_path)] == ["a", "b", "c"]
