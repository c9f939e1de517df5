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
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import dataclasses
import hashlib
import io
import json
import math
import multiprocessing
import os
import pickle
import socket
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal, TextIO

import numpy as np

from gbp_gtsam.provenance import versions

__all__ = [
    "Case",
    "case_id",
    "flatten",
    "load_results",
    "results_table",
    "run_sweep",
]

Executor = Literal["process", "serial", "dask"]

#: Seconds to wait for a Dask scheduler given by address to answer.
SCHEDULER_TIMEOUT = 5.0
CaseFn = Callable[["Case"], dict]

#: Columns every flattened row starts with (see :func:`results_table`).
BASE_COLUMNS = ("case_id", "name", "seed", "status", "error", "duration_s")

#: Statuses of a finished case (kept on resume): ``"ok"``, or ``"flagged"`` when the case
#: function's result has a truthy ``"flagged"`` entry (it ran to the end, but its result
#: must not be averaged with the others: e.g. robots the guard flagged as non-physical).
DONE = ("ok", "flagged")


def _flagged(result: Mapping | None) -> bool:
    return bool(result and result.get("flagged"))


def _to_json(obj: Any) -> Any:
    """``json.dumps`` fallback: numpy scalars and arrays become Python numbers and lists."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} object is not JSON serialisable")


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


@dataclasses.dataclass(frozen=True)
class Case:
    """One simulation case: plain data only, so it can be sent to any worker.

    Attributes:
        name: a human-readable label (need not be unique, but the id must be).
        params: JSON-serialisable dict, e.g. ``{"scenario": "junction", "mode": "pt",
            "planning__comms_failure": 0.3}``; stored as its JSON round-trip (tuples
            become lists).
        seed: the seed ``fn`` must derive all its randomness from.
    """

    name: str
    params: dict[str, Any] = dataclasses.field(default_factory=dict)
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise TypeError(f"Case.name = {self.name!r}: expected a string")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer):
            raise TypeError(f"Case {self.name!r}: seed = {self.seed!r}: expected an integer")
        if not isinstance(self.params, Mapping):
            raise TypeError(f"Case {self.name!r}: params = {self.params!r}: expected a dict")
        try:
            params = json.loads(_canonical(dict(self.params)))
        except (TypeError, ValueError) as exc:
            raise TypeError(
                f"Case {self.name!r}: params must be JSON-serialisable (str keys, finite "
                f"numbers, strings, bools, None, lists, dicts): {exc}"
            ) from None
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "params", params)

    def __hash__(self) -> int:
        return hash(self.id)

    def to_dict(self) -> dict[str, Any]:
        """Plain data: ``{"name", "params", "seed"}``."""
        return {"name": self.name, "params": self.params, "seed": self.seed}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Case:
        """Inverse of :meth:`to_dict`."""
        return cls(name=d["name"], params=dict(d.get("params", {})), seed=d.get("seed", 0))

    @property
    def id(self) -> str:
        """Stable id: the first 16 hex digits of SHA-256 of the case's sorted-key JSON."""
        return case_id(self)

    def rng(self) -> np.random.Generator:
        """``numpy.random.default_rng(self.seed)``."""
        return np.random.default_rng(self.seed)


def case_id(case: Case) -> str:
    """The stable id of ``case`` (names its result file ``cases/<id>.json``)."""
    return hashlib.sha256(_canonical(case.to_dict()).encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------- worker side


def _fn_name(fn: Callable) -> str:
    return f"{getattr(fn, '__module__', '?')}:{getattr(fn, '__qualname__', repr(fn))}"


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def _error_of(exc: BaseException) -> dict[str, str]:
    return {
        "type": type(exc).__name__,
        "message": str(exc),
        "traceback": "".join(traceback.format_exception(exc)),
    }


def _execute(fn: CaseFn, case: Case, attempt: int = 1, marker_dir: str | None = None) -> dict:
    """Run one case in the current process and return its record (never raises ``Exception``).

    ``marker_dir``: if given, a ``<id>.running`` file marks the case as running until it
    returns, so that the parent can tell which cases were running when a worker died.
    """
    cid = case.id
    marker = Path(marker_dir, f"{cid}.running") if marker_dir else None
    if marker is not None:
        marker.write_text(json.dumps({"pid": os.getpid(), "started": _now()}))
    started, t0 = _now(), time.perf_counter()
    result, error = None, None
    try:
        out = fn(case)
        if not isinstance(out, Mapping):
            raise TypeError(f"fn must return a dict, got {type(out).__name__}")
        try:
            result = json.loads(json.dumps(dict(out), default=_to_json))
        except (TypeError, ValueError) as exc:
            raise TypeError(f"fn's result is not JSON-serialisable: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - every failure of a case is recorded
        result, error = None, _error_of(exc)
    finally:
        if marker is not None:
            marker.unlink(missing_ok=True)
    return {
        "case_id": cid,
        "case": case.to_dict(),
        "status": "failed" if error is not None else ("flagged" if _flagged(result) else "ok"),
        "result": result,
        "error": error,
        "attempts": attempt,
        "fn": _fn_name(fn),
        "timing": {
            "started": started,
            "finished": _now(),
            "duration_s": time.perf_counter() - t0,
        },
        "worker": {"host": socket.gethostname(), "pid": os.getpid()},
        "versions": versions(),
    }


# ----------------------------------------------------------------------------- files


def _write_json(path: Path, data: Any) -> None:
    """Write JSON atomically: a temporary file in the same folder, then ``os.replace``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(data, f, indent=1, default=_to_json)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _write_text(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _read_record(path: Path) -> dict | None:
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) else None


def _finished(path: Path, case: Case) -> dict | None:
    """The stored record of ``case`` if it is valid and finished (:data:`DONE`), else None."""
    rec = _read_record(path)
    if (
        rec is None
        or rec.get("status") not in DONE
        or rec.get("case_id") != case.id
        or rec.get("case") != case.to_dict()
        or not isinstance(rec.get("result"), dict)
    ):
        return None
    return rec


# ----------------------------------------------------------------------------- progress


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}"
    return f"{s // 60:02d}:{s % 60:02d}"


class _Progress:
    """A one-line progress bar on a TTY; otherwise a line at most every ``interval`` s."""

    def __init__(self, total: int, skipped: int, enabled: bool, stream: TextIO | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.total, self.skipped = total, skipped
        self.done, self.failed, self.flagged = skipped, 0, 0
        self.enabled = enabled and total > 0
        self.tty = self.enabled and bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = 0.1 if self.tty else 5.0
        self.t0 = time.monotonic()
        self.last = -math.inf

    def update(self, status: str | None = None, name: str = "") -> None:
        if status is not None:
            self.done += 1
            self.failed += status == "failed"
            self.flagged += status == "flagged"
        self._show(name, status, final=False)

    def close(self) -> None:
        self._show("", None, final=True)

    def _line(self) -> str:
        elapsed = time.monotonic() - self.t0
        ran = self.done - self.skipped
        left = self.total - self.done
        eta = _hms(elapsed / ran * left) if ran else "--:--"
        parts = [f"{self.done}/{self.total} done"]
        if self.skipped:
            parts.append(f"{self.skipped} resumed")
        parts.append(f"{self.failed} failed")
        if self.flagged:
            parts.append(f"{self.flagged} flagged")
        parts += [f"{_hms(elapsed)} elapsed", f"ETA {eta}"]
        return ", ".join(parts)

    def _show(self, name: str, status: str | None, final: bool) -> None:
        if not self.enabled or not (self.tty or final or status is not None):
            return
        now = time.monotonic()
        if not final and now - self.last < self.interval:
            return
        self.last = now
        if self.tty:
            width = 24
            filled = int(width * self.done / self.total)
            bar = "#" * filled + "." * (width - filled)
            self.stream.write(f"\r[{bar}] {self._line()}\x1b[K" + ("\n" if final else ""))
        else:
            last = f" (last: {name} {status})" if status is not None else ""
            self.stream.write(f"sweep: {self._line()}{last}\n")
        self.stream.flush()


# ----------------------------------------------------------------------------- runner


class _State:
    """Bookkeeping of one sweep: statuses, records, files."""

    def __init__(self, cases: Sequence[Case], out_dir: Path, fn: CaseFn, progress: bool):
        self.cases = list(cases)
        self.out_dir = out_dir
        self.case_dir = out_dir / "cases"
        self.case_dir.mkdir(parents=True, exist_ok=True)
        self.fn = fn
        self.records: dict[str, dict] = {}
        self.status: dict[str, str] = {}
        for c in self.cases:
            rec = _finished(self.path(c), c)
            if rec is not None:
                self.records[c.id] = rec
                self.status[c.id] = rec["status"]
            else:
                self.status[c.id] = "pending"
        for stale in self.case_dir.glob("*.running"):
            stale.unlink(missing_ok=True)
        self.todo = [c for c in self.cases if self.status[c.id] not in DONE]
        self.progress = _Progress(len(self.cases), len(self.cases) - len(self.todo), progress)

    def path(self, case: Case) -> Path:
        return self.case_dir / f"{case.id}.json"

    def record(self, case: Case, rec: dict, final: bool = True) -> None:
        """Store a finished attempt; ``final=False`` for a failure that will be retried."""
        _write_json(self.path(case), rec)
        self.records[case.id] = rec
        self.status[case.id] = rec["status"]
        if final:
            self.progress.update(rec["status"], case.name)

    def running_markers(self) -> set[str]:
        return {p.name.split(".")[0] for p in self.case_dir.glob("*.running")}

    def finish(self) -> None:
        """Write ``manifest.json`` and ``results.csv`` (also after an interruption)."""
        for stale in self.case_dir.glob("*.running"):
            stale.unlink(missing_ok=True)
        counts: dict[str, int] = {}
        for s in self.status.values():
            counts[s] = counts.get(s, 0) + 1
        manifest = {
            "fn": _fn_name(self.fn),
            "updated": _now(),
            "total": len(self.cases),
            "counts": counts,
            "cases": [
                {
                    "id": c.id,
                    "name": c.name,
                    "seed": c.seed,
                    "params": c.params,
                    "status": self.status[c.id],
                    "file": f"cases/{c.id}.json",
                }
                for c in self.cases
            ],
        }
        _write_json(self.out_dir / "manifest.json", manifest)
        rows = [self.records[c.id] for c in self.cases if c.id in self.records]
        _write_text(self.out_dir / "results.csv", _csv_text(rows))
        self.progress.close()


def _check_sweep(
    cases: list[Case], fn: CaseFn, executor: str, workers: int | None, retries: int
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
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers = {workers!r}: expected an integer >= 1")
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
    out_dir: str | os.PathLike,
    *,
    executor: Executor = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    retries: int = 0,
) -> list[dict]:
    """Run ``fn(case)`` for every case not already finished in ``out_dir``; return all records.

    Args:
        cases: plain-data cases with distinct ids.
        fn: importable top-level ``fn(case) -> dict``; must seed its randomness from
            ``case.seed``.
        out_dir: where ``cases/*.json``, ``manifest.json`` and ``results.csv`` go; reusing it
            resumes the sweep (valid finished records are kept, the rest re-run).
        executor: ``"process"`` (a spawn-context ``ProcessPoolExecutor``), ``"serial"`` (in
            this process) or ``"dask"`` (``distributed``; needs the ``dask`` extra).
        workers: processes (default ``min(cases to run, os.cpu_count())``); for dask, the
            ``LocalCluster`` size when ``scheduler`` is None.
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
    _check_sweep(cases, fn, executor, workers, retries)
    if executor == "dask":
        dist = _import_distributed()

    state = _State(cases, Path(out_dir), fn, progress)
    n_workers = workers or max(1, min(len(state.todo), os.cpu_count() or 1))
    try:
        if state.todo:
            if executor == "serial":
                _run_serial(state, retries)
            elif executor == "process":
                _run_process(state, retries, n_workers)
            else:
                _run_dask(state, retries, n_workers, scheduler, dist)
    finally:
        state.finish()
    return [state.records[c.id] for c in cases]


def _run_serial(state: _State, retries: int) -> None:
    for case in state.todo:
        for attempt in range(1, retries + 2):
            rec = _execute(state.fn, case, attempt)
            last = rec["status"] != "failed" or attempt == retries + 1
            state.record(case, rec, final=last)
            if last:
                break


def _run_process(state: _State, retries: int, n_workers: int) -> None:
    ctx = multiprocessing.get_context("spawn")
    pool = cf.ProcessPoolExecutor(
        max_workers=n_workers,
        mp_context=ctx,
        initializer=_die_with_parent,
        initargs=(os.getpid(),),
    )
    marker_dir = str(state.case_dir)
    futures: dict[cf.Future, tuple[Case, int]] = {}

    def submit(case: Case, attempt: int) -> None:
        futures[pool.submit(_execute, state.fn, case, attempt, marker_dir)] = (case, attempt)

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
                _report_broken(state, broken)
        clean = True
    finally:
        if clean:
            pool.shutdown(wait=True)
        else:  # interrupted or broken: don't wait for running cases
            pool.shutdown(wait=False, cancel_futures=True)
            # ProcessPoolExecutor has no public way to stop running workers.
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                if proc.is_alive():
                    proc.terminate()


def _die_with_parent(parent: int) -> None:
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


def _report_broken(state: _State, exc: BrokenProcessPool) -> None:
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


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError as exc:
        raise ImportError(
            "executor='dask' needs dask and distributed: pip install 'gbp_gtsam[dask]'"
        ) from exc
    return distributed


def _run_dask(
    state: _State, retries: int, n_workers: int, scheduler: str | None, dist: Any
) -> None:
    cluster = None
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
        client = dist.Client(cluster)
    else:
        try:
            client = dist.Client(scheduler, timeout=SCHEDULER_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConnectionError(
                f"no Dask scheduler answered at {scheduler!r} within {SCHEDULER_TIMEOUT:g} s "
                f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); "
                "expected the address of a running scheduler, e.g. tcp://HOST:8786"
            ) from None
    futures: dict[Any, tuple[Case, int]] = {}
    try:
        todo = state.todo
        first = client.map(
            _execute,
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
                rec = _execute(_raiser(exc), case, attempt)
                rec["fn"] = _fn_name(state.fn)
            retry = rec["status"] == "failed" and attempt <= retries
            state.record(case, rec, final=not retry)
            if retry:
                new = client.submit(
                    _execute,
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

    def fn(case: Case) -> dict:
        raise exc

    return fn


# ----------------------------------------------------------------------------- results


def load_results(out_dir: str | os.PathLike) -> list[dict]:
    """All readable records in ``out_dir``: in manifest order, else sorted by case name."""
    out = Path(out_dir)
    manifest = _read_record(out / "manifest.json")
    if manifest is not None and isinstance(manifest.get("cases"), list):
        recs = [_read_record(out / entry["file"]) for entry in manifest["cases"]]
        return [r for r in recs if r is not None]
    recs = [r for p in sorted((out / "cases").glob("*.json")) if (r := _read_record(p))]
    return sorted(recs, key=lambda r: (r.get("case", {}).get("name", ""), r.get("case_id", "")))


def _scalars(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Scalar leaves of a nested dict, keys joined with '.'; lists are left out."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_scalars(v, key + "."))
        elif v is None or isinstance(v, bool | int | float | str):
            out[key] = v
    return out


def flatten(record: Mapping[str, Any]) -> dict[str, Any]:
    """One flat row of a record: :data:`BASE_COLUMNS`, case params, scalar result fields.

    Nested keys are joined with ``.``; a result field whose name is already a column gets
    the prefix ``result.``. ``error`` is the exception type of a failed case.
    """
    case = record.get("case", {})
    err = record.get("error") or {}
    row: dict[str, Any] = {
        "case_id": record.get("case_id"),
        "name": case.get("name"),
        "seed": case.get("seed"),
        "status": record.get("status"),
        "error": err.get("type", ""),
        "duration_s": record.get("timing", {}).get("duration_s"),
    }
    for k, v in _scalars(case.get("params", {})).items():
        row.setdefault(k, v)
    for k, v in _scalars(record.get("result") or {}).items():
        row[f"result.{k}" if k in row else k] = v
    return row


def _columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    cols: dict[str, None] = dict.fromkeys(BASE_COLUMNS)
    for r in rows:
        cols.update(dict.fromkeys(r))
    return list(cols)


def _csv_text(records: Sequence[Mapping[str, Any]]) -> str:
    rows = [flatten(r) for r in records]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=_columns(rows), restval="", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def results_table(
    records: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None
) -> str:
    """A fixed-width text table of records (see :func:`flatten` for the column names).

    Raises:
        KeyError: a requested column is in no row.
    """
    rows = [flatten(r) for r in records]
    available = _columns(rows)
    cols = list(columns) if columns is not None else available
    missing = [c for c in cols if c not in available]
    if missing:
        raise KeyError(f"unknown column {missing[0]!r}; available: {', '.join(available)}")

    def fmt(v: Any) -> str:
        if v is None:
            return ""
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    cells = [[fmt(r.get(c)) for c in cols] for r in rows]
    widths = [max([len(c)] + [len(row[i]) for row in cells]) for i, c in enumerate(cols)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True)).rstrip()]
    lines.append("  ".join("-" * w for w in widths))
    lines += [
        "  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)).rstrip() for row in cells
    ]
    return "\n".join(lines)
