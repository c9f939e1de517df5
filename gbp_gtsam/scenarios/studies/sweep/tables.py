"""Records as rows: one flat row per record (case params and scalar result fields), the
``results.csv`` text and a fixed-width text table."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from typing import Any

#: Columns every flattened row starts with (see :func:`results_table`).
BASE_COLUMNS = ("case_id", "name", "seed", "status", "error", "duration_s")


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


def csv_text(records: Sequence[Mapping[str, Any]]) -> str:
    """``results.csv``: a header of every column (:data:`BASE_COLUMNS` first), then one
    :func:`flatten` row per record."""
    rows = [flatten(r) for r in records]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=_columns(rows), restval="", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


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
    cells = [[_cell(r.get(c)) for c in cols] for r in rows]
    widths = [max([len(c)] + [len(row[i]) for row in cells]) for i, c in enumerate(cols)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True)).rstrip()]
    lines.append("  ".join("-" * w for w in widths))
    lines += [
        "  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)).rstrip() for row in cells
    ]
    return "\n".join(lines)
