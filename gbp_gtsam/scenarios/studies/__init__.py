"""Studies over many runs: the paper's experiments, the sweeps that run their cases, and GBP
at frozen planner states against the joint optimum.

:mod:`.experiments` (the experiments by name, :func:`run_experiment`), one module per
experiment (:mod:`.table1`, :mod:`.comms_failure`, :mod:`.distributed_vs_centralised`,
:mod:`.junction_flow`), :mod:`.cases` (what one case runs and returns), :mod:`.statistics`
and :mod:`.writers` (what the reports share), :mod:`.sweep` (resumable parallel sweeps of
plain-data cases) and :mod:`.frozen`.
"""

from gbp_gtsam.scenarios.studies.cases import RUN_KEYS, SCALAR_METRICS, run_case, run_frozen_case
from gbp_gtsam.scenarios.studies.comms_failure import CommsFailure, comms_markdown
from gbp_gtsam.scenarios.studies.distributed_vs_centralised import DistributedVsCentralised
from gbp_gtsam.scenarios.studies.experiments import EXPERIMENTS, Experiment, run_experiment
from gbp_gtsam.scenarios.studies.frozen import FrozenRun, frozen_copy, run_frozen
from gbp_gtsam.scenarios.studies.junction_flow import JunctionFlow
from gbp_gtsam.scenarios.studies.statistics import mean_std, over_runs, seed_list
from gbp_gtsam.scenarios.studies.sweep import (
    BASE_COLUMNS,
    DONE,
    SCHEDULER_TIMEOUT,
    Case,
    CaseFn,
    Executor,
    case_id,
    flatten,
    load_results,
    results_table,
    run_sweep,
)
from gbp_gtsam.scenarios.studies.table1 import (
    PAPER_TABLE1,
    PLANNER_LABEL,
    Table1,
    table1_markdown,
    table1_rows,
    table1_runs_markdown,
)

__all__ = [
    "BASE_COLUMNS",
    "DONE",
    "EXPERIMENTS",
    "PAPER_TABLE1",
    "PLANNER_LABEL",
    "RUN_KEYS",
    "SCALAR_METRICS",
    "SCHEDULER_TIMEOUT",
    "Case",
    "CaseFn",
    "CommsFailure",
    "DistributedVsCentralised",
    "Executor",
    "Experiment",
    "FrozenRun",
    "JunctionFlow",
    "Table1",
    "case_id",
    "comms_markdown",
    "flatten",
    "frozen_copy",
    "load_results",
    "mean_std",
    "over_runs",
    "results_table",
    "run_case",
    "run_experiment",
    "run_frozen",
    "run_frozen_case",
    "run_sweep",
    "seed_list",
    "table1_markdown",
    "table1_rows",
    "table1_runs_markdown",
]
