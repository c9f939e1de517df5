"""Where a sweep's cases run: in this process, in spawned worker processes that die with
the sweep's process, or on a Dask cluster; each retries failed cases and stores every
finished record as it arrives."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import sys
import time
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from gbp_gtsam.scenarios.studies.sweep.case import Case
from gbp_gtsam.scenarios.studies.sweep.store import SweepState
from gbp_gtsam.scenarios.studies.sweep.worker import DONE, CaseFn, execute, fn_name

#: Seconds to wait for a Dask scheduler given by address to answer.
SCHEDULER_TIMEOUT = 5.0


def run_serial(state: SweepState, retries: int) -> None:
    """Run the cases to do one after another in this process."""
    for case in state.todo:
        for attempt in range(1, retries + 2):
            rec = execute(state.fn, case, attempt)
            last = rec["status"] != "failed" or attempt == retries + 1
            state.record(case, rec, final=last)
            if last:
                break


def run_process(state: SweepState, retries: int, n_workers: int) -> None:
    """Run the cases to do in a spawn-context ``ProcessPoolExecutor`` of ``n_workers``
    (each worker ends with this process, :func:`die_with_parent`).

    Raises:
        BrokenProcessPool: a worker died (see :func:`report_broken`).
    """
    ctx = multiprocessing.get_context("spawn")
    pool = cf.ProcessPoolExecutor(
        max_workers=n_workers,
        mp_context=ctx,
        initializer=die_with_parent,
        initargs=(os.getpid(),),
    )
    marker_dir = str(state.case_dir)
    futures: dict[cf.Future[dict[str, Any]], tuple[Case, int]] = {}

    def submit(case: Case, attempt: int) -> None:
        futures[pool.submit(execute, state.fn, case, attempt, marker_dir)] = (case, attempt)

    clean = False
    try:
        for case in state.todo:
            submit(case, 1)
        while futures:
            done, _ = cf.wait(futures, timeout=0.5, return_when=cf.FIRST_COMPLETED)
            state.progress.update()
            broken: BrokenProcessPool | None = None
            for fut in done:
                case, attempt = futures.pop(fut)
                try:
                    rec = fut.result()
                except BrokenProcessPool as exc:
                    broken = exc
                    continue
                retry = rec["status"] == "failed" and attempt <= retries
                state.record(case, rec, final=not retry)
                if retry:
                    submit(case, attempt + 1)
            if broken is not None:
                # keep results that arrived before the pool broke but were not yet collected
                for fut, (case, _attempt) in list(futures.items()):
                    if fut.done() and fut.exception() is None:
                        state.record(case, fut.result())
                report_broken(state, broken)
        clean = True
    finally:
        if clean:
            pool.shutdown(wait=True)
        else:  # interrupted or broken: don't wait for running cases
            # ProcessPoolExecutor has no public way to stop running workers, and shutdown()
            # drops its table of them (Python 3.11: ``_processes = None``): take it first,
            # or the workers run their cases to the end and the interpreter's exit waits.
            workers = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for proc in workers:
                if proc.is_alive():
                    proc.terminate()


def die_with_parent(parent: int) -> None:
    """Worker initializer: end this worker when the sweep's process dies, even by SIGKILL
    (which runs no cleanup). On Linux the kernel sends SIGKILL to the worker
    (``prctl(PR_SET_PDEATHSIG)``); elsewhere a daemon thread checks the parent every
    second. Once the workers are gone, multiprocessing's resource tracker (which runs
    until every process holding its pipe has exited) ends too."""
    import signal
    import threading

    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            PR_SET_PDEATHSIG = 1
            if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
                if os.getppid() != parent:  # the parent died before prctl took effect
                    os._exit(1)
                return
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(1.0)

    threading.Thread(target=watch, name="sweep-parent-watch", daemon=True).start()


def report_broken(state: SweepState, exc: BrokenProcessPool) -> None:
    """Mark unfinished cases, and raise ``BrokenProcessPool`` naming the running ones."""
    running = state.running_markers()
    lost = [c for c in state.todo if state.status[c.id] not in (*DONE, "failed")]
    for c in lost:
        state.status[c.id] = "interrupted" if c.id in running else "pending"
    names = [c.name for c in lost if c.id in running]
    kept = sum(s in (*DONE, "failed") for s in state.status.values())
    raise BrokenProcessPool(
        "a worker process died abruptly (segfault, os._exit, out of memory?) while running "
        f"{'one of ' if len(names) != 1 else ''}{', '.join(map(repr, names)) or 'unknown cases'}; "
        f"{kept} of {len(state.cases)} records are saved in {state.out_dir}, "
        f"{len(lost)} cases did not finish; run the sweep again to resume "
        "(or run the suspect case with executor='serial' to see the crash)"
    ) from exc


def import_distributed() -> Any:
    """The ``distributed`` module, or an ``ImportError`` naming the ``dask`` extra."""
    try:
        import distributed
    except ImportError as exc:
        raise ImportError(
            "executor='dask' needs dask and distributed: pip install 'gbp_gtsam[dask]'"
        ) from exc
    return distributed


def _dask_client(n_workers: int, scheduler: str | None, dist: Any) -> tuple[Any, Any]:
    """``(client, cluster)``: a loopback ``LocalCluster`` of ``n_workers`` single-threaded
    processes (``scheduler`` None), or ``(client of scheduler, None)``.

    Raises:
        ConnectionError: no scheduler answered at ``scheduler`` within
            :data:`SCHEDULER_TIMEOUT`.
    """
    if scheduler is None:
        import logging

        cluster = dist.LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        return dist.Client(cluster), cluster
    try:
        return dist.Client(scheduler, timeout=SCHEDULER_TIMEOUT), None
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConnectionError(
            f"no Dask scheduler answered at {scheduler!r} within {SCHEDULER_TIMEOUT:g} s "
            f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); "
            "expected the address of a running scheduler, e.g. tcp://HOST:8786"
        ) from None


def run_dask(
    state: SweepState, retries: int, n_workers: int, scheduler: str | None, dist: Any
) -> None:
    """Run the cases to do on a Dask cluster (``dist``: the ``distributed`` module); a case
    that takes its worker down (``KilledWorker``) is recorded as failed like any other."""
    client, cluster = _dask_client(n_workers, scheduler, dist)
    futures: dict[Any, tuple[Case, int]] = {}
    try:
        todo = state.todo
        first = client.map(
            execute,
            [state.fn] * len(todo),
            todo,
            pure=False,
            key=[f"sweep-{c.id}-1" for c in todo],
        )
        futures.update({f: (c, 1) for f, c in zip(first, todo, strict=True)})
        pending = dist.as_completed(first)
        for fut in pending:
            case, attempt = futures.pop(fut)
            try:
                rec = fut.result()
            except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: the case crashed it
                rec = execute(_raiser(exc), case, attempt)
                rec["fn"] = fn_name(state.fn)
            retry = rec["status"] == "failed" and attempt <= retries
            state.record(case, rec, final=not retry)
            if retry:
                new = client.submit(
                    execute,
                    state.fn,
                    case,
                    attempt + 1,
                    pure=False,
                    key=f"sweep-{case.id}-{attempt + 1}",
                )
                futures[new] = (case, attempt + 1)
                pending.add(new)
    finally:
        if futures:
            client.cancel(list(futures))
        client.close()
        if cluster is not None:
            cluster.close()


def _raiser(exc: BaseException) -> CaseFn:
    """A case function that raises ``exc`` (records a scheduler-side failure like any other)."""

    def fn(case: Case) -> dict[str, Any]:
        raise exc

    return fn
