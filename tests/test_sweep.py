"""The sweep runner: executors agree, resume, failures, crashes, interrupts, CSV, progress."""

from __future__ import annotations

import csv
import io
import json
import sys
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
import pytest
import sweep_cases

from gbp_gtsam.scenarios.studies.sweep import (
    Case,
    _Progress,
    case_id,
    load_results,
    results_table,
    run_sweep,
)


def make_cases(n: int = 4, **params) -> list[Case]:
    # the first case is slow: in parallel executors the others finish before it
    return [
        Case(f"c{i}", {"scenario": "junction", "sleep": 0.6 if i == 0 else 0.01, **params}, 100 + i)
        for i in range(n)
    ]


def results_of(records: list[dict]) -> list[dict]:
    return [r["result"] for r in records]


def test_case_is_plain_data_with_stable_id():
    a = Case("a", {"x": 1, "y": [1, 2], "planning__comms_failure": 0.3}, seed=3)
    b = Case("a", {"planning__comms_failure": 0.3, "y": (1, 2), "x": 1}, seed=3)
    assert a == b and a.id == b.id == case_id(a) and hash(a) == hash(b)
    assert len(a.id) == 16 and int(a.id, 16) >= 0
    assert Case("a", {"x": 1}, seed=4).id != Case("a", {"x": 1}, seed=3).id
    assert Case.from_dict(json.loads(json.dumps(a.to_dict()))) == a
    assert b.params["y"] == [1, 2]
    assert a.rng().normal() == np.random.default_rng(3).normal()
    with pytest.raises(TypeError, match="JSON-serialisable"):
        Case("bad", {"obj": object()})
    with pytest.raises(TypeError, match="seed"):
        Case("bad", {}, seed=1.5)
    with pytest.raises(AttributeError):
        a.seed = 5  # frozen
    with pytest.raises(ValueError, match="duplicate case"):
        run_sweep([a, b], sweep_cases.draw, "unused", executor="serial")


def test_executors_agree_deterministic_and_ordered(tmp_path):
    distributed = pytest.importorskip("distributed")
    assert distributed
    cases = make_cases(4)
    expected = [sweep_cases.draw(c) for c in cases]
    expected = json.loads(json.dumps(expected, default=float))
    serial = run_sweep(cases, sweep_cases.draw, tmp_path / "s", executor="serial", progress=False)
    proc = run_sweep(cases, sweep_cases.draw, tmp_path / "p", workers=2, progress=False)
    dask = run_sweep(
        cases, sweep_cases.draw, tmp_path / "d", executor="dask", workers=2, progress=False
    )
    for records in (serial, proc, dask):
        assert [r["case"]["name"] for r in records] == ["c0", "c1", "c2", "c3"]
        assert all(r["status"] == "ok" and r["attempts"] == 1 for r in records)
        assert results_of(records) == expected
    # the parallel runs really ran elsewhere, and finished out of order
    assert {r["worker"]["pid"] for r in proc} != {serial[0]["worker"]["pid"]}
    finished = sorted(proc, key=lambda r: r["timing"]["finished"])
    assert [r["case"]["name"] for r in finished] != ["c0", "c1", "c2", "c3"]
    # a different seed gives different numbers
    other = run_sweep(
        [Case("c0", cases[0].params, seed=7)], sweep_cases.draw, tmp_path / "o", progress=False
    )
    assert other[0]["result"]["value"] != expected[0]["value"]
    rec = json.loads((tmp_path / "p" / "cases" / f"{cases[0].id}.json").read_text())
    assert rec["case"] == cases[0].to_dict() and rec["versions"]["gtsam"]
    assert rec["fn"] == "sweep_cases:draw" and rec["timing"]["duration_s"] > 0
    assert load_results(tmp_path / "d") == dask


def test_resume_reruns_only_missing_or_invalid(tmp_path):
    markers = tmp_path / "markers"
    markers.mkdir()
    cases = make_cases(4, marker_dir=str(markers))
    out = tmp_path / "out"
    first = run_sweep(cases, sweep_cases.recording, out, executor="serial", progress=False)
    assert sorted(p.name.split(".")[0] for p in markers.iterdir()) == ["c0", "c1", "c2", "c3"]
    for p in markers.iterdir():
        p.unlink()
    (out / "cases" / f"{cases[1].id}.json").unlink()
    (out / "cases" / f"{cases[3].id}.json").write_text('{"truncated": ')  # corrupt
    again = run_sweep(cases, sweep_cases.recording, out, workers=2, progress=False)
    assert sorted(p.name.split(".")[0] for p in markers.iterdir()) == ["c1", "c3"]
    assert results_of(again) == results_of(first)
    for p in markers.iterdir():
        p.unlink()
    run_sweep(cases, sweep_cases.recording, out, progress=False)  # all done: nothing runs
    assert list(markers.iterdir()) == []
    manifest = json.loads((out / "manifest.json").read_text())
    assert [c["name"] for c in manifest["cases"]] == ["c0", "c1", "c2", "c3"]
    assert manifest["counts"] == {"ok": 4}
    assert not list((out / "cases").glob(".*tmp"))


@pytest.mark.parametrize("executor", ["serial", "process"])
def test_failing_case_is_recorded_and_others_finish(tmp_path, executor):
    cases = make_cases(3)
    cases[1] = Case("bad", {"fail": True}, seed=1)
    records = run_sweep(cases, sweep_cases.draw, tmp_path, executor=executor, progress=False)
    assert [r["status"] for r in records] == ["ok", "failed", "ok"]
    err = records[1]["error"]
    assert err["type"] == "ValueError" and err["message"] == "case bad asked to fail"
    assert "sweep_cases.py" in err["traceback"] and records[1]["result"] is None
    stored = json.loads((tmp_path / "cases" / f"{cases[1].id}.json").read_text())
    assert stored["status"] == "failed" and stored["error"]["type"] == "ValueError"
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["counts"] == {"ok": 2, "failed": 1}


def test_retries_and_bad_results(tmp_path):
    state = tmp_path / "state"
    state.mkdir()
    cases = make_cases(2, state_dir=str(state))
    once = run_sweep(cases, sweep_cases.flaky, tmp_path / "a", executor="serial", progress=False)
    assert [r["status"] for r in once] == ["failed", "failed"]
    for p in state.iterdir():
        p.unlink()
    records = run_sweep(cases, sweep_cases.flaky, tmp_path / "b", retries=1, progress=False)
    assert [(r["status"], r["attempts"]) for r in records] == [("ok", 2), ("ok", 2)]
    bad = run_sweep(cases[:1], sweep_cases.not_a_dict, tmp_path / "c", progress=False)
    assert bad[0]["status"] == "failed" and "must return a dict" in bad[0]["error"]["message"]
    with pytest.raises(TypeError, match="top-level function"):
        run_sweep(cases, lambda c: {}, tmp_path / "d", progress=False)


def test_worker_crash_keeps_finished_results(tmp_path):
    cases = [Case(f"ok{i}", {"sleep": 0.01}, seed=i) for i in range(4)]
    cases.append(Case("crash", {"sleep": 0.5, "exit": True}, seed=9))
    with pytest.raises(BrokenProcessPool, match="'crash'") as info:
        run_sweep(cases, sweep_cases.draw, tmp_path, workers=2, progress=False)
    assert "4 of 5 records are saved" in str(info.value)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert [c["status"] for c in manifest["cases"]] == ["ok"] * 4 + ["interrupted"]
    assert len(load_results(tmp_path)) == 4
    assert not list((tmp_path / "cases").glob("*.running"))
    # resuming without the crashing case runs nothing and returns the kept results
    again = run_sweep(cases[:4], sweep_cases.draw, tmp_path, executor="serial", progress=False)
    assert results_of(again) == results_of(load_results(tmp_path))


def test_keyboard_interrupt_keeps_finished_results(tmp_path):
    cases = make_cases(4)
    cases[2] = Case("stop", {"interrupt": True}, seed=2)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(cases, sweep_cases.draw, tmp_path, executor="serial", progress=False)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert [c["status"] for c in manifest["cases"]] == ["ok", "ok", "pending", "pending"]
    assert [r["case"]["name"] for r in load_results(tmp_path)] == ["c0", "c1"]


def test_csv_and_table(tmp_path):
    cases = make_cases(3)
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


def test_progress_output(tmp_path, capsys):
    run_sweep(make_cases(2), sweep_cases.draw, tmp_path, executor="serial")
    err = capsys.readouterr().err
    assert "sweep: 2/2 done, 0 failed" in err and "\r" not in err
    run_sweep(make_cases(2), sweep_cases.draw, tmp_path, executor="serial", progress=False)
    assert capsys.readouterr().err == ""

    class TTY(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = TTY()
    bar = _Progress(total=4, skipped=1, enabled=True, stream=stream)
    bar.update("ok", "a")
    bar.update("failed", "b")
    bar.close()
    out = stream.getvalue()
    assert out.startswith("\r[") and out.endswith("\n")
    assert "3/4 done, 1 resumed, 1 failed" in out and "ETA" in out


def test_dask_missing_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(ImportError, match=r"gbp_gtsam\[dask\]"):
        run_sweep(make_cases(1), sweep_cases.draw, tmp_path, executor="dask")
    assert not Path(tmp_path, "manifest.json").exists()
