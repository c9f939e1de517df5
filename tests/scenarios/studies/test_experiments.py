"""The experiments: tiny end-to-end runs through the CLI, resume, Dask, the duration option."""

from __future__ import annotations

import csv
import dataclasses
import json

import pytest

from gbp_gtsam import cli
from gbp_gtsam.scenarios.studies import (
    EXPERIMENTS,
    CommsFailure,
    DistributedVsCentralised,
    Table1,
    run_experiment,
)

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


def test_experiment_set_applies_a_setting_to_every_run(tiny, tmp_path, capsys):
    """``--set`` reaches every case: each record's result is what ``run_case`` returns for
    the hand-built case with the setting, and its scenario has the setting; a folder
    resumed without it runs its cases anew beside the first ones (other case ids)."""
    from gbp_gtsam.scenarios.studies.cases import case_scenario, run_case
    from gbp_gtsam.scenarios.studies.sweep import Case

    out = tmp_path / "cf"
    args = ["experiment", "comms-failure", "--out", str(out), "--no-progress",
            "--executor", "serial", "--duration", "0.7"]
    assert cli.main([*args, "--set", "planning.horizon=2.5"]) == 0
    printed = capsys.readouterr()
    assert "4 of 4 cases ran" in printed.err
    assert printed.out.startswith("settings of every run: planning.horizon = 2.5\n")
    records = [json.loads(p.read_text()) for p in (out / "cases").glob("*.json")]
    assert len(records) == 4
    for r in records:
        c = Case.from_dict(r["case"])
        assert c.params["planning__horizon"] == 2.5
        assert case_scenario(c).planning.horizon == 2.5
        again = run_case(Case(c.name, {k: v for k, v in c.params.items()}, c.seed))
        assert _numbers([{"case": r["case"], "result": again}]) == _numbers([r])
    assert {row["planning__horizon"] for row in _csv(out / "results.csv")} == {"2.5"}
    assert cli.main(args) == 0  # without the setting: other cases, run anew
    printed = capsys.readouterr()
    assert "4 of 4 cases ran" in printed.err and "settings" not in printed.out
    assert len(list((out / "cases").glob("*.json"))) == 8
