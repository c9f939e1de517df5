""":func:`run_sweep`: check the cases, resume from the folder, run the rest on an executor."""

from __future__ import annotations

import os
import pickle
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Literal

from gbp_gtsam.scenarios.studies.sweep.case import Case
from gbp_gtsam.scenarios.studies.sweep.executors import (
    import_distributed,
    run_dask,
    run_process,
    run_serial,
)
from gbp_gtsam.scenarios.studies.sweep.store import SweepState
from gbp_gtsam.scenarios.studies.sweep.worker import CaseFn

#: At most this many worker processes on this machine (``executor="process"``, or ``"dask"``'s
#: local cluster): each is a Python with gtsam and numpy (0.1-1 GB at the paper's sizes), and
#: ``--workers 100000`` on a sweep of as many cases started as many processes.
MAX_LOCAL_WORKERS = 256

#: Where the cases run (see :func:`run_sweep`).
Executor = Literal["process", "serial", "dask"]


def check_workers(executor: str, workers: int | None, scheduler: str | None = None) -> None:
    """Raise ValueError unless ``workers`` is None or an integer in ``[1,``
    :data:`MAX_LOCAL_WORKERS` ``]`` (the bound when the workers are local: the process
    executor, or dask's local cluster)."""
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ValueError(f"workers = {workers!r}: expected an integer >= 1")
    local = executor == "process" or executor == "dask" and scheduler is None
    if local and workers is not None and workers > MAX_LOCAL_WORKERS:
        raise ValueError(
            f"workers = {workers}: expected at most {MAX_LOCAL_WORKERS} worker processes on "
            f"one machine (this one has {os.cpu_count()} CPUs; MAX_LOCAL_WORKERS of "
            f"{__name__}); for more, a Dask cluster (executor='dask' with a scheduler)"
        )


def _check_sweep(
    cases: list[Case],
    fn: CaseFn,
    executor: str,
    workers: int | None,
    retries: int,
    scheduler: str | None = None,
) -> None:
    """Raise on arguments :func:`run_sweep` cannot run: non-cases, duplicate cases, an
    unknown executor, bad ``retries``/``workers``, an ``fn`` worker processes cannot
    receive."""
    for c in cases:
        if not isinstance(c, Case):
            raise TypeError(f"expected Case objects, got {type(c).__name__}: {c!r}")
    seen: dict[str, Case] = {}
    for c in cases:
        if c.id in seen:
            raise ValueError(
                f"duplicate case: {c.name!r} has the same name, params and seed "
                f"as {seen[c.id].name!r} (id {c.id})"
            )
        seen[c.id] = c
    if executor not in ("process", "serial", "dask"):
        raise ValueError(f"executor = {executor!r}: expected 'process', 'serial' or 'dask'")
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ValueError(f"retries = {retries!r}: expected an integer >= 0")
    check_workers(executor, workers, scheduler)
    if executor == "process":
        try:
            pickle.dumps(fn)
        except Exception as exc:  # noqa: BLE001
            raise TypeError(
                f"fn = {fn!r} cannot be sent to worker processes ({exc}); use an importable "
                "top-level function, or executor='serial'"
            ) from None


def run_sweep(
    cases: Iterable[Case],
    fn: CaseFn,
    out_dir: str | os.PathLike[str],
    *,
    executor: Executor = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    retries: int = 0,
) -> list[dict[str, Any]]:
    """Run ``fn(case)`` for every case not already finished in ``out_dir``; return all records.

    Args:
        cases: plain-data cases with distinct ids.
        fn: importable top-level ``fn(case) -> dict``; must seed its randomness from
            ``case.seed``.
        out_dir: where ``cases/*.json``, ``manifest.json`` and ``results.csv`` go; reusing it
            resumes the sweep (valid finished records are kept, the rest re-run).
        executor: ``"process"`` (a spawn-context ``ProcessPoolExecutor``), ``"serial"`` (in
            this process) or ``"dask"`` (``distributed``; needs the ``dask`` extra).
        workers: processes (default ``min(cases to run, os.cpu_count())``; at most
            :data:`MAX_LOCAL_WORKERS`); for dask, the ``LocalCluster`` size when
            ``scheduler`` is None.
        scheduler: dask scheduler address, e.g. ``"tcp://127.0.0.1:8786"``; None starts a
            ``LocalCluster`` on loopback.
        progress: a progress bar on stderr (on a non-TTY, a line at most every 5 s).
        retries: how many more times a case whose ``fn`` raised is run.

    Returns:
        One record per case, in the order of ``cases``: ``{"case_id", "case", "status"
        ("ok" | "flagged" | "failed"), "result" (fn's dict or None), "error" (None or {"type",
        "message", "traceback"}), "attempts", "fn", "timing", "worker", "versions"}``.

    Raises:
        KeyboardInterrupt: re-raised after the finished records, manifest and CSV are saved.
        concurrent.futures.process.BrokenProcessPool: a worker process died (segfault,
            ``os._exit``); the message names the cases that were running; finished records
            are saved and re-running the sweep resumes from them.
        ImportError: ``executor="dask"`` without ``dask``/``distributed`` installed.
    """
    cases = list(cases)
    _check_sweep(cases, fn, executor, workers, retries, scheduler)
    if executor == "dask":
        dist = import_distributed()

    state = SweepState(cases, Path(out_dir), fn, progress)
    n_workers = workers or max(1, min(len(state.todo), os.cpu_count() or 1))
    try:
        if state.todo:
            if executor == "serial":
                run_serial(state, retries)
            elif executor == "process":
                run_process(state, retries, n_workers)
            else:
                run_dask(state, retries, n_workers, scheduler, dist)
    finally:
        state.finish()
    return [state.records[c.id] for c in cases]
