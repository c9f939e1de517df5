"""The studies' old module paths (before 0.2) keep every public name, with a warning."""

from __future__ import annotations

import importlib

import pytest

import gbp_gtsam.scenarios.studies as studies
from gbp_gtsam.scenarios.studies import frozen, sweep

#: the public names of the old modules gbp_gtsam.experiments, gbp_gtsam.sweep and
#: gbp_gtsam.scenarios.frozen, and where they are now
OLD = {
    "gbp_gtsam.experiments": (studies, [
        "Case", "CommsFailure", "DistributedVsCentralised", "EXPERIMENTS", "JunctionFlow",
        "PAPER_TABLE1", "PLANNER_LABEL", "RUN_KEYS", "SCALAR_METRICS", "Table1",
        "comms_markdown", "run_case", "run_experiment", "run_sweep", "table1_markdown",
        "table1_rows", "table1_runs_markdown",
    ]),
    "gbp_gtsam.sweep": (sweep, [
        "BASE_COLUMNS", "Case", "CaseFn", "DONE", "Executor", "SCHEDULER_TIMEOUT", "case_id",
        "flatten", "load_results", "results_table", "run_sweep",
    ]),
    "gbp_gtsam.scenarios.frozen": (frozen, ["FrozenRun", "frozen_copy", "run_frozen"]),
}


@pytest.mark.parametrize("old", sorted(OLD))
def test_old_paths_give_the_new_objects_with_a_warning(old):
    new, names = OLD[old]
    module = importlib.import_module(old)
    for name in names:
        with pytest.warns(DeprecationWarning, match=f"{old} moved to {new.__name__}"):
            assert getattr(module, name) is getattr(new, name), name


def test_the_stage_exports_what_its_modules_hold():
    for name in studies.__all__:
        assert getattr(studies, name) is not None, name
    assert set(sweep.__all__) <= set(studies.__all__)
