"""Table I's rows and Markdown from synthetic records: the paper's order, pooled per-robot
PPD, PT vs WT, the interval over runs, flagged runs, ORCA beside WT and PT."""

from __future__ import annotations

import math

import pytest

from gbp_gtsam.scenarios.studies import PAPER_TABLE1, table1_markdown, table1_rows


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


def test_table1_rows_place_orca_beside_wt_and_pt_with_jerk():
    def rec(modality, mode, planner, jerk):
        params = {"mode": mode, "planner": planner, "tags": {"modality": modality}}
        return {
            "case": {"name": f"{modality}-{mode}", "params": params, "seed": 0},
            "status": "ok",
            "result": {
                "robots": len(jerk),
                "ppd_magics_per_robot": [0.5] * len(jerk),
                "ppd_rmse_per_robot": [0.5] * len(jerk),
                "mean_squared_jerk_per_robot": list(jerk),
                "inter_robot_collisions": 0,
                "environment_collisions": 0,
            },
        }

    rows = table1_rows(
        [
            rec("collaborative", "orca", "sp", [4.0, 8.0]),
            rec("collaborative", "pt", "sp", [1.0, 3.0]),
            rec("collaborative", "wt", "sp", [2.0]),
        ]
    )
    assert [r["method"] for r in rows] == ["WT", "PT", "ORCA"]
    orca = rows[2]
    assert orca["jerk_mean"] == pytest.approx(6.0)
    assert orca["jerk_std"] == pytest.approx(math.sqrt(8.0))
    assert math.isnan(orca["paper_ppd_mean"]) and orca["change_magics_pct"] is None
    md = table1_markdown(rows).splitlines()
    assert md[0].rstrip().endswith("| jerk² mean | jerk² std |")
    assert md[4].startswith("| collaborative | ORCA | SP |") and md[4].endswith("| 6 | 2.83 |")
