"""A sweep's results folder, written and read in one place, and the resume state over it::

    out_dir/
        cases/<case id>.json   one record per case (written atomically when it finishes)
        cases/<case id>.running  while a worker runs the case (removed when it returns)
        manifest.json          every case of the last sweep and its status
        results.csv            flattened case params + scalar result fields
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gbp_gtsam.scenarios.studies.sweep.case import Case, json_default
from gbp_gtsam.scenarios.studies.sweep.progress import Progress
from gbp_gtsam.scenarios.studies.sweep.tables import csv_text
from gbp_gtsam.scenarios.studies.sweep.worker import DONE, CaseFn, fn_name, now


def write_json(path: Path, data: Any) -> None:
    """Write JSON atomically: a temporary file in the same folder, then ``os.replace``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(data, f, indent=1, default=json_default)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text(path: Path, text: str) -> None:
    """Write text atomically (as :func:`write_json`), newlines untranslated."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_record(path: Path) -> dict[str, Any] | None:
    """The JSON object stored at ``path``; None if it is missing, unreadable or not an object."""
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) else None


def finished_record(path: Path, case: Case) -> dict[str, Any] | None:
    """The stored record of ``case`` if it is valid and finished (:data:`DONE`), else None."""
    rec = read_record(path)
    if (
        rec is None
        or rec.get("status") not in DONE
        or rec.get("case_id") != case.id
        or rec.get("case") != case.to_dict()
        or not isinstance(rec.get("result"), dict)
    ):
        return None
    return rec


def load_results(out_dir: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """All readable records in ``out_dir``: in manifest order, else sorted by case name."""
    out = Path(out_dir)
    manifest = read_record(out / "manifest.json")
    if manifest is not None and isinstance(manifest.get("cases"), list):
        recs = [read_record(out / entry["file"]) for entry in manifest["cases"]]
        return [r for r in recs if r is not None]
    found = [r for p in sorted((out / "cases").glob("*.json")) if (r := read_record(p))]
    return sorted(found, key=lambda r: (r.get("case", {}).get("name", ""), r.get("case_id", "")))


class SweepState:
    """Bookkeeping of one sweep over its folder: which cases are finished (read back on
    resume), their records and statuses, the ``.running`` markers, the progress line, and
    the manifest and CSV written at the end.

    Attributes:
        cases: every case of the sweep, in order; ``todo``: those still to run.
        records: case id -> its latest record; ``status``: case id -> ``"pending"``, a
            record's status, or ``"interrupted"`` (running when a worker died).
    """

    def __init__(self, cases: Sequence[Case], out_dir: Path, fn: CaseFn, progress: bool):
        self.cases = list(cases)
        self.out_dir = out_dir
        self.case_dir = out_dir / "cases"
        self.case_dir.mkdir(parents=True, exist_ok=True)
        self.fn = fn
        self.records: dict[str, dict[str, Any]] = {}
        self.status: dict[str, str] = {}
        for c in self.cases:
            rec = finished_record(self.path(c), c)
            if rec is not None:
                self.records[c.id] = rec
                self.status[c.id] = rec["status"]
            else:
                self.status[c.id] = "pending"
        for stale in self.case_dir.glob("*.running"):
            stale.unlink(missing_ok=True)
        self.todo = [c for c in self.cases if self.status[c.id] not in DONE]
        self.progress = Progress(len(self.cases), len(self.cases) - len(self.todo), progress)

    def path(self, case: Case) -> Path:
        """Where ``case``'s record is stored."""
        return self.case_dir / f"{case.id}.json"

    def record(self, case: Case, rec: dict[str, Any], final: bool = True) -> None:
        """Store a finished attempt; ``final=False`` for a failure that will be retried."""
        write_json(self.path(case), rec)
        self.records[case.id] = rec
        self.status[case.id] = rec["status"]
        if final:
            self.progress.update(rec["status"], case.name)

    def running_markers(self) -> set[str]:
        """Ids of the cases whose ``.running`` marker is there (a worker runs them)."""
        return {p.name.split(".")[0] for p in self.case_dir.glob("*.running")}

    def finish(self) -> None:
        """Write ``manifest.json`` and ``results.csv`` (also after an interruption)."""
        for stale in self.case_dir.glob("*.running"):
            stale.unlink(missing_ok=True)
        counts: dict[str, int] = {}
        for s in self.status.values():
            counts[s] = counts.get(s, 0) + 1
        manifest = {
            "fn": fn_name(self.fn),
            "updated": now(),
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
        write_json(self.out_dir / "manifest.json", manifest)
        rows = [self.records[c.id] for c in self.cases if c.id in self.records]
        write_text(self.out_dir / "results.csv", csv_text(rows))
        self.progress.close()
