"""Resumable, parallel sweeps of independent simulation cases.

A sweep runs ``fn(case) -> dict`` for every :class:`Case` and keeps each result on disk::

    out_dir/
        cases/<case id>.json   one record per case (written atomically when it finishes)
        manifest.json          every case of the last sweep and its status
        results.csv            flattened case params + scalar result fields

Rules for ``fn``:

* an importable top-level function (it is pickled by reference and sent to worker
  processes); it receives only the plain-data :class:`Case`, so it builds its own GTSAM
  objects inside the worker (they cannot be pickled);
* deterministic per case: seed every random generator from ``case.seed``, e.g.
  ``rng = numpy.random.default_rng(case.seed)`` (or :meth:`Case.rng`); the runner never
  seeds anything for you;
* returns a JSON-serialisable ``dict`` (numpy scalars and arrays are converted).

Starting a sweep again with the same ``out_dir`` skips cases whose record is valid and
finished, ``"ok"`` or ``"flagged"`` (see :data:`DONE`); failed, missing and corrupt ones
run again. An interrupted sweep (``KeyboardInterrupt``, a worker process that dies) keeps
everything finished so far.

Example::

    cases = [Case(f"junction-{p}-{s}", {"scenario": "junction", "planning__comms_failure": p}, s)
             for p in (0.0, 0.3, 0.6) for s in range(10)]
    records = run_sweep(cases, mypkg.experiments.run_case, "out/comms")
    print(results_table(records, ["name", "planning__comms_failure", "makespan"]))

The modules: :mod:`.case` (:class:`Case`), :mod:`.worker` (one attempt of one case, its
record), :mod:`.store` (the folder above: records, resume state, manifest, CSV),
:mod:`.executors` (serial, worker processes, Dask), :mod:`.progress`, :mod:`.tables` (records
as rows) and :mod:`.runner` (:func:`run_sweep`).
"""

from gbp_gtsam.scenarios.studies.sweep.case import Case, case_id
from gbp_gtsam.scenarios.studies.sweep.executors import SCHEDULER_TIMEOUT
from gbp_gtsam.scenarios.studies.sweep.runner import Executor, run_sweep
from gbp_gtsam.scenarios.studies.sweep.store import load_results
from gbp_gtsam.scenarios.studies.sweep.tables import BASE_COLUMNS, flatten, results_table
from gbp_gtsam.scenarios.studies.sweep.worker import DONE, CaseFn

__all__ = [
    "BASE_COLUMNS",
    "DONE",
    "SCHEDULER_TIMEOUT",
    "Case",
    "CaseFn",
    "Executor",
    "case_id",
    "flatten",
    "load_results",
    "results_table",
    "run_sweep",
]
