"""The executors: serial, process and Dask agree; failures, retries, a worker crash and an
interrupt keep what finished."""

from __future__ import annotations

import json
import sys
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import pytest

from gbp_gtsam.scenarios.studies.sweep import Case, load_results, run_sweep

from . import sweep_cases


def test_executors_agree_deterministic_and_ordered(tmp_path):
    distributed = pytest.importorskip("distributed")
    assert distributed
    cases = sweep_cases.make_cases(4)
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
        assert sweep_cases.results_of(records) == expected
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
    assert rec["fn"] == f"{sweep_cases.__name__}:draw" and rec["timing"]["duration_s"] > 0
    assert load_results(tmp_path / "d") == dask


@pytest.mark.parametrize("executor", ["serial", "process"])
def test_failing_case_is_recorded_and_others_finish(tmp_path, executor):
    cases = sweep_cases.make_cases(3)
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
    cases = sweep_cases.make_cases(2, state_dir=str(state))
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
    assert sweep_cases.results_of(again) == sweep_cases.results_of(load_results(tmp_path))


def test_keyboard_interrupt_keeps_finished_results(tmp_path):
    cases = sweep_cases.make_cases(4)
    cases[2] = Case("stop", {"interrupt": True}, seed=2)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(cases, sweep_cases.draw, tmp_path, executor="serial", progress=False)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert [c["status"] for c in manifest["cases"]] == ["ok", "ok", "pending", "pending"]
    assert [r["case"]["name"] for r in load_results(tmp_path)] == ["c0", "c1"]


def test_dask_missing_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(ImportError, match=r"gbp_gtsam\[dask\]"):
        run_sweep(sweep_cases.make_cases(1), sweep_cases.draw, tmp_path, executor="dask")
    assert not Path(tmp_path, "manifest.json").exists()


@pytest.mark.parametrize("executor", ["process", "dask"])
def test_more_local_workers_than_a_machine_takes_are_refused_before_anything(tmp_path, executor):
    from gbp_gtsam.scenarios.studies.sweep.runner import MAX_LOCAL_WORKERS

    out = tmp_path / "o"
    with pytest.raises(ValueError, match=rf"workers = 100000: expected at most "
                                         rf"{MAX_LOCAL_WORKERS} worker processes on one machine"):
        run_sweep(sweep_cases.make_cases(2), sweep_cases.draw, out, executor=executor,
                  workers=100_000, progress=False)
    assert not out.exists()


def test_the_cli_refuses_workers_beyond_the_bound(tmp_path, capsys):
    from gbp_gtsam import cli

    out = tmp_path / "o"
    code = cli.main(["experiment", "comms-failure", "--out", str(out), "--workers", "100000",
                     "--no-progress"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_BAD_INPUT and "workers = 100000: expected at most" in err, err
    assert not out.exists()
