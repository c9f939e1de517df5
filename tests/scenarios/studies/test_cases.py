"""What one case runs and returns: a run's scalars seeded from the case, a frozen-state
case, and the case function's path recorded in old sweep folders."""

from __future__ import annotations

import importlib

import pytest

from gbp_gtsam.scenarios.studies import Case, run_case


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
    a = run_case(case)
    assert a["steps"] == 3 and a["robots"] == 2 and len(a["gaps"]) == 3
    assert a["gap_mean"] == pytest.approx(sum(a["gaps"]) / 3)
    b = run_case(case)
    assert {k: v for k, v in a.items() if "time" not in k} == {
        k: v for k, v in b.items() if "time" not in k
    }


def test_a_frozen_case_runs_gbp_at_the_state_against_the_joint_optimum():
    spec = {"state_steps": 5, "iterations": 20, "settings": {"damping": 0.5}}
    params = {"scenario": "circle", "robots__count": 2, "robots__circle_radius": 3.0,
              "frozen": spec, "tags": {"kind": "frozen"}}
    out = run_case(Case("f", params, seed=0))
    assert set(out) == {"robots", "linked_pairs", "time_s", "position_gap", "velocity_gap",
                        "final_gap"}
    assert out["robots"] == 2 and out["linked_pairs"] == 1 and out["time_s"] == 0.5
    assert len(out["position_gap"]) == len(out["velocity_gap"]) == 20
    assert out["final_gap"] == out["position_gap"][-1]
    assert out == run_case(Case("f", params, seed=0))  # no wall-clock field: all of it repeats


def test_a_frozen_case_needs_the_gbp_planner():
    params = {"scenario": "circle", "mode": "orca", "robots__count": 2,
              "frozen": {"state_steps": 1, "iterations": 1}}
    pytest.importorskip("pyrvo")
    with pytest.raises(TypeError, match="frozen-state case needs the GBP planner"):
        run_case(Case("f", params, seed=0))


def test_the_case_function_recorded_in_old_sweep_folders_is_run_case():
    """Committed folders (docs/results/*/manifest.json) name ``gbp_gtsam.experiments:run_case``:
    that path still leads to the case function (through the old module path)."""
    module, name = "gbp_gtsam.experiments:run_case".split(":")
    with pytest.warns(DeprecationWarning, match="moved to gbp_gtsam.scenarios.studies"):
        fn = getattr(importlib.import_module(module), name)
    assert fn is run_case
    assert f"{run_case.__module__}:{run_case.__qualname__}" == (
        "gbp_gtsam.scenarios.studies.cases:run_case"
    )
