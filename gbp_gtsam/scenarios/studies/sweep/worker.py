"""The worker side: run the case function on one case, in whatever process this is, and
describe the attempt as the case's record (status, result or error, timing, worker,
versions; plain JSON data)."""

from __future__ import annotations

import json
import os
import socket
import time
import traceback
from collections.abc import Callable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from gbp_gtsam.provenance import versions
from gbp_gtsam.scenarios.studies.sweep.case import Case, json_default

#: A case function: an importable top-level ``fn(case) -> dict``.
CaseFn = Callable[[Case], dict[str, Any]]

#: Statuses of a finished case (kept on resume): ``"ok"``, or ``"flagged"`` when the case
#: function's result has a truthy ``"flagged"`` entry (it ran to the end, but its result
#: must not be averaged with the others: e.g. robots the guard flagged as non-physical).
DONE = ("ok", "flagged")


def fn_name(fn: Callable[..., Any]) -> str:
    """``module:qualname`` of a case function (the ``"fn"`` of records and the manifest)."""
    return f"{getattr(fn, '__module__', '?')}:{getattr(fn, '__qualname__', repr(fn))}"


def now() -> str:
    """The current UTC time, ISO 8601 to the millisecond."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def error_of(exc: BaseException) -> dict[str, str]:
    """``{"type", "message", "traceback"}`` of an exception."""
    return {
        "type": type(exc).__name__,
        "message": str(exc),
        "traceback": "".join(traceback.format_exception(exc)),
    }


def _flagged(result: Mapping[str, Any] | None) -> bool:
    return bool(result and result.get("flagged"))


def execute(
    fn: CaseFn, case: Case, attempt: int = 1, marker_dir: str | None = None
) -> dict[str, Any]:
    """Run one case in the current process and return its record (never raises ``Exception``).

    ``marker_dir``: if given, a ``<id>.running`` file marks the case as running until it
    returns, so that the parent can tell which cases were running when a worker died.
    """
    cid = case.id
    marker = Path(marker_dir, f"{cid}.running") if marker_dir else None
    if marker is not None:
        marker.write_text(json.dumps({"pid": os.getpid(), "started": now()}))
    started, t0 = now(), time.perf_counter()
    result, error = None, None
    try:
        out = fn(case)
        if not isinstance(out, Mapping):
            raise TypeError(f"fn must return a dict, got {type(out).__name__}")
        try:
            result = json.loads(json.dumps(dict(out), default=json_default))
        except (TypeError, ValueError) as exc:
            raise TypeError(f"fn's result is not JSON-serialisable: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - every failure of a case is recorded
        result, error = None, error_of(exc)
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
        "fn": fn_name(fn),
        "timing": {
            "started": started,
            "finished": now(),
            "duration_s": time.perf_counter() - t0,
        },
        "worker": {"host": socket.gethostname(), "pid": os.getpid()},
        "versions": versions(),
    }
