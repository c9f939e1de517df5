"""The experiments: tiny end-to-end runs through the CLI, the Table I writer, resume, Dask."""

from __future__ import annotations

import csv
import dataclasses
import json
import math

import pytest

from gbp_gtsam import cli
from gbp_gtsam.scenarios.studies import experiments
from gbp_gtsam.scenarios.studies.experiments import (
    EXPERIMENTS,
    PAPER_TABLE1,
    CommsFailure,
    DistributedVsCentralised,
    Table1,
    run_experiment,
    table1_markdown,
    table1_rows,
)
from gbp_gtsam.scenarios.studies.sweep import Case

TINY = {
    "table1": dataclasses.replace(
        Table1(),
        rows=(
            ("solo", "wt", "rrtstar"),
            ("solo", "pt", "rrtstar"),
            ("collaborative", "wt", "sp"),
            ("collaborative", "pt", "sp"),
        ),
        seeds=1,
        robots=2,
        duration=1.5,
        spawn_rate=2.0,
    ),
    "comms-failure": dataclasses.replace(CommsFailure(), gammas=(0.0, 0.5), robots=2, duration=1.5),
    "distributed-vs-centralised": dataclasses.replace(
        DistributedVsCentralised(),
        robots=2,
        steps=4,
        iterations=((2, 2), (5, 5)),
        baseline_iterations=(5, 5),
        gammas=(0.0, 0.5),
        r_comms=(20.0,),
        frozen_states=(
            ("circle: 2 robots", "circle", 5, (("robots__count", 2),
                                                ("robots__circle_radius", 3.0))),
        ),
        frozen_settings=(("undamped", ()), ("α = 0.5", (("damping", 0.5),))),
        frozen_iterations=20,
    ),
}

OUTPUTS = {
    "table1": ["table1.csv", "table1.md"],
    "comms-failure": [
        "comms_failure.md",
        "comms_failure_runs.csv",
        "comms_failure_means.csv",
        "comms_failure_collisions.png",
        "comms_failure_ppd.png",
    ],
    "distributed-vs-centralised": [
        "dvc_summary.csv",
        "dvc_gaps.csv",
        "dvc_gap.png",
        "dvc_gap_per_step.png",
        "dvc_time.png",
        "dvc_frozen.csv",
        "dvc_frozen.png",
    ],
}


@pytest.fixture
def tiny(monkeypatch):
    for name, exp in TINY.items():
        monkeypatch.setitem(EXPERIMENTS, name, exp)


def _csv(path):
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def test_experiments_are_frozen_data():
    for exp in EXPERIMENTS.values():
        assert dataclasses.is_dataclass(exp)
        with pytest.raises(dataclasses.FrozenInstanceError):
            exp.name = "x"  # type: ignore[misc]
    cases = EXPERIMENTS["comms-failure"].cases()
    assert {c.params["planning__comms_failure"] for c in cases} == {
        0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7
    }  # fmt: skip
    assert {c.params["mode"] for c in cases} == {"wt", "pt"}
    full = EXPERIMENTS["comms-failure"].cases(full=True)
    assert len(full) == 8 * 2 * 5 and {c.params["robots__count"] for c in full} == {1200}
    t1 = EXPERIMENTS["table1"].cases(full=True)
    collab_rrt = [c for c in t1 if c.name.startswith("table1-collaborative-wt-rrtstar")]
    assert sorted(c.seed for c in collab_rrt) == [0, 31, 227, 252, 805]
    assert {c.params["robots__count"] for c in collab_rrt} == {100}
    assert all("robots__spawn_rate" not in c.params for c in collab_rrt)  # the scenario's 0.5
    # every one of SP's 190 robots is due within the 300 s run
    for c in (c for c in t1 if c.name.startswith("table1-collaborative-pt-sp")):
        due_last = (c.params["robots__count"] - 1) / c.params["robots__spawn_rate"]
        assert c.params["robots__count"] == 190 and due_last < c.params["duration"]
    dvc = EXPERIMENTS["distributed-vs-centralised"].cases()
    assert len({c.id for c in dvc}) == len(dvc)
    assert any(c.params.get("solver") == "lm" for c in dvc)
    frozen = [c for c in dvc if c.params.get("frozen")]
    assert len(frozen) == 16 and {c.params["frozen"]["iterations"] for c in frozen} == {300}


@pytest.mark.parametrize("name", sorted(TINY))
def test_experiment_end_to_end_through_cli(name, tiny, tmp_path, capsys):
    out = tmp_path / name
    args = ["experiment", name, "--out", str(out), "--no-progress", "--executor", "serial"]
    assert cli.main(args) == 0
    printed = capsys.readouterr()
    for f in OUTPUTS[name]:
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    assert (out / "manifest.json").is_file() and (out / "results.csv").is_file()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["counts"] == {"ok": manifest["total"]}
    assert f"{manifest['total']} of {manifest['total']} cases ran" in printed.err
    if name == "table1":
        md = (out / "table1.md").read_text()
        assert md.strip() in printed.out
        rows = _csv(out / "table1.csv")
        assert [(r["modality"], r["method"], r["planner"]) for r in rows] == [
            ("solo", "WT", "RRT*"),
            ("solo", "PT", "RRT*"),
            ("collaborative", "WT", "SP"),
            ("collaborative", "PT", "SP"),
        ]
        assert float(rows[0]["paper_ppd_mean"]) == 1.03
        assert float(rows[3]["paper_ppd_mean"]) == 0.54
    if name == "comms-failure":
        means = _csv(out / "comms_failure_means.csv")
        assert {(m["mode"], float(m["gamma"])) for m in means} == {
            ("WT", 0.0), ("PT", 0.0), ("WT", 0.5), ("PT", 0.5)
        }  # fmt: skip
        assert len(_csv(out / "comms_failure_runs.csv")) == 4
        assert all("inter_robot_collisions_ci95" in m for m in means)
        md = (out / "comms_failure.md").read_text()
        assert md.startswith("| γ | runs |") and "| 0.5 | 1/1 |" in md
    if name == "distributed-vs-centralised":
        summary = _csv(out / "dvc_summary.csv")
        assert {r["axis"] for r in summary} == {"iterations", "gamma", "r_comms"}
        for r in summary:
            assert float(r["gap_mean"]) >= 0 and float(r["gbp_time_per_step_s"]) > 0
            assert float(r["lm_time_per_step_s"]) > 0
        assert len(_csv(out / "dvc_gaps.csv")) > 0


def test_resume_runs_no_case(tiny, tmp_path, capsys):
    out = tmp_path / "comms"
    args = ["experiment", "comms-failure", "--out", str(out), "--no-progress"]
    assert cli.main([*args, "--executor", "process", "--workers", "2"]) == 0
    first = capsys.readouterr().err
    assert "4 of 4 cases ran" in first
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "cases").glob("*.json")}
    timings = {p.name: json.loads(p.read_text())["timing"] for p in (out / "cases").glob("*.json")}
    assert len(stamps) == 4
    assert cli.main([*args, "--executor", "serial"]) == 0
    second = capsys.readouterr().err
    assert "0 of 4 cases ran (4 resumed)" in second
    assert {p.name: p.stat().st_mtime_ns for p in (out / "cases").glob("*.json")} == stamps
    assert {
        p.name: json.loads(p.read_text())["timing"] for p in (out / "cases").glob("*.json")
    } == timings
    assert (out / "comms_failure_collisions.png").is_file()


def _fake(modality, mode, planner, ppd_magics, ppd_rmse, inter=0, env=0, seed=0):
    params = {"scenario": "x", "mode": mode, "planner": planner, "tags": {"modality": modality}}
    return {
        "case": {"name": f"{modality}-{mode}-{planner}-{seed}", "params": params, "seed": seed},
        "status": "ok",
        "result": {
            "robots": len(ppd_magics),
            "ppd_magics_per_robot": list(ppd_magics),
            "ppd_rmse_per_robot": list(ppd_rmse),
            "ppd_magics": None,
            "ppd_rmse": None,
            "inter_robot_collisions": inter,
            "environment_collisions": env,
        },
    }


def test_table1_writer_on_synthetic_results():
    records = [
        # given out of order: the writer sorts rows into the paper's order
        _fake("collaborative", "pt", "sp", [0.5, 0.7], [0.4, 0.6], inter=1, seed=0),
        _fake("collaborative", "pt", "sp", [0.6], [0.5], inter=3, seed=1),
        _fake("solo", "pt", "rrtstar", [0.75], [0.9]),
        _fake("solo", "wt", "rrtstar", [1.0], [1.2], seed=0),
        _fake("solo", "wt", "rrtstar", [1.0], [0.8], seed=1),
        _fake("collaborative", "wt", "sp", [0.8, 0.8, 0.8], [1.0, 1.0, 1.0], env=2),
        {"case": {"name": "bad", "params": {}, "seed": 0}, "status": "failed", "result": None},
    ]
    rows = table1_rows(records)
    keys = [(r["modality"], r["method"], r["planner"]) for r in rows]
    assert keys == [
        ("solo", "WT", "RRT*"),
        ("solo", "PT", "RRT*"),
        ("collaborative", "WT", "SP"),
        ("collaborative", "PT", "SP"),
    ]
    for r, k in zip(rows, keys, strict=True):
        paper = PAPER_TABLE1[k]
        assert (r["paper_ppd_mean"], r["paper_ppd_std"]) == paper[:2]
        assert (r["paper_inter_robot"], r["paper_environment"]) == paper[2:]
    solo_wt, solo_pt, sp_wt, sp_pt = rows
    assert solo_wt["runs"] == 2 and solo_wt["ppd_magics_mean"] == pytest.approx(1.0)
    assert solo_wt["ppd_rmse_mean"] == pytest.approx(1.0)
    assert solo_wt["ppd_rmse_std"] == pytest.approx(0.2 * math.sqrt(2))  # sample std, ddof 1
    assert solo_wt["change_magics_pct"] is None and solo_wt["paper_change_pct"] is None
    assert solo_pt["change_magics_pct"] == pytest.approx(-25.0)
    assert solo_pt["change_rmse_pct"] == pytest.approx(-10.0)
    assert solo_pt["paper_change_pct"] == pytest.approx(100 * (0.74 - 1.03) / 1.03)
    # collaborative SP PT: per-robot values pooled over runs (0.5, 0.7, 0.6)
    assert sp_pt["ppd_magics_mean"] == pytest.approx(0.6)
    assert sp_pt["ppd_magics_std"] == pytest.approx(math.sqrt(0.02 / 2))  # sample std
    assert sp_pt["inter_robot"] == pytest.approx(2.0) and sp_wt["environment"] == 2.0
    assert sp_pt["change_magics_pct"] == pytest.approx(-25.0)
    assert sp_pt["change_rmse_pct"] == pytest.approx(-50.0)
    assert sp_pt["paper_change_pct"] == pytest.approx(100 * (0.54 - 0.64) / 0.64)
    md = table1_markdown(rows)
    lines = md.splitlines()
    assert lines[0].startswith("| modality | method | planner |")
    assert lines[2].startswith("| solo | WT | RRT* | 2 | 1.00 | 0.00 | 1.03 | 0.11 | – | – |")
    assert "| -25 % | -28 % |" in lines[3]
    assert "| collaborative | PT | SP |" in lines[5] and "| -16 % |" in lines[5]
    assert "`sqrt(mean d)`" in md and "infinite lines" in md  # the paper's numbers' formula
    # over runs: SP PT's runs have PPD means 0.6 and 0.6 (magics), collisions 1 and 3;
    # the 95 % CI half-width with n = 2 is t(0.975, 1) = 12.706 times s / sqrt(2)
    assert sp_pt["ppd_runs_mean"] == pytest.approx(0.6) and sp_pt["ppd_runs_std"] == 0.0
    assert sp_pt["inter_robot_ci95"] == pytest.approx(12.7062047 * math.sqrt(2) / math.sqrt(2))
    assert solo_pt["ppd_runs_ci95"] != solo_pt["ppd_runs_ci95"]  # one run: no interval (NaN)
    assert "| collaborative | PT | SP | 2 | 0 | 0.60 ± 0.00 | ± 0.00 | 0.54 | outside |" in md


def test_table1_interval_over_runs_and_the_paper_beside_it():
    runs = [_fake("collaborative", "pt", "sp", [m], [m], seed=i) for i, m in
            enumerate([0.5, 0.6, 0.7])]
    (row,) = table1_rows(runs)
    half = 4.30265273 * 0.1 / math.sqrt(3)  # t(0.975, 2) s / sqrt(n), s = 0.1
    assert row["ppd_runs_mean"] == pytest.approx(0.6) and row["ppd_runs_std"] == pytest.approx(0.1)
    assert row["ppd_runs_ci95"] == pytest.approx(half)
    assert "| 0.60 ± 0.10 | ± 0.25 | 0.54 | within |" in table1_markdown([row])
    far = [_fake("collaborative", "pt", "sp", [m], [m], seed=i) for i, m in
           enumerate([0.9, 1.0, 1.1])]
    (row,) = table1_rows(far)
    assert f"outside ({(1.0 - 0.54) / half:.1f}× the half-width)" in table1_markdown([row])


def test_table1_counts_flagged_runs_and_leaves_them_out():
    ok = _fake("collaborative", "wt", "sp", [0.8], [1.0], seed=0)
    bad = dict(_fake("collaborative", "wt", "sp", [9.0], [9.0], seed=1), status="flagged")
    (row,) = table1_rows([ok, bad])
    assert row["runs"] == 1 and row["runs_flagged"] == 1
    assert row["ppd_magics_mean"] == pytest.approx(0.8)  # the flagged run's 9.0 left out
    md = table1_markdown([row])
    assert "| collaborative | WT | SP | 1 | 1 |" in md


def test_run_case_returns_scalars_and_seeds_from_case():
    case = Case(
        "c",
        {
            "scenario": "circle",
            "robots__count": 2,
            "steps": 3,
            "record_gap": True,
            "tags": {"kind": "gap"},
        },
        seed=5,
    )
    a = experiments.run_case(case)
    assert a["steps"] == 3 and a["robots"] == 2 and len(a["gaps"]) == 3
    assert a["gap_mean"] == pytest.approx(sum(a["gaps"]) / 3)
    b = experiments.run_case(case)
    assert {k: v for k, v in a.items() if "time" not in k} == {
        k: v for k, v in b.items() if "time" not in k
    }


def _numbers(records):
    return [
        (r["case"]["name"], {k: v for k, v in r["result"].items() if "time" not in k})
        for r in records
    ]


@pytest.mark.slow
def test_dask_local_cluster_matches_serial(tmp_path):
    exp = dataclasses.replace(TINY["comms-failure"], gammas=(0.5,))
    serial = run_experiment(exp, tmp_path / "serial", executor="serial", progress=False)
    dask = run_experiment(exp, tmp_path / "dask", executor="dask", workers=2, progress=False)
    assert dask["ran"] == 2
    assert _numbers(serial["records"]) == _numbers(dask["records"])
    assert {r["worker"]["pid"] for r in dask["records"]} != {serial["records"][0]["worker"]["pid"]}


def test_experiment_duration_sets_the_runs_simulated_time(tiny, tmp_path, capsys):
    out = tmp_path / "cf"
    args = ["experiment", "comms-failure", "--out", str(out), "--no-progress",
            "--executor", "serial", "--duration", "0.7"]
    assert cli.main(args) == 0
    runs = _csv(out / "comms_failure_runs.csv")
    steps = [json.loads(p.read_text())["result"]["steps"] for p in (out / "cases").glob("*.json")]
    assert len(runs) == 4 and set(steps) == {7}  # 0.7 s at dt 0.1 s (TINY's is 1.5 s)
    bad = ["experiment", "distributed-vs-centralised", "--out", str(tmp_path / "d"),
           "--no-progress", "--executor", "serial", "--duration", "3"]
    assert cli.main(bad) == cli.EXIT_BAD_INPUT
    assert "has no duration" in capsys.readouterr().err
