"""What the experiments' report writers share: the records that count, CSV files, Markdown
table cells and a headless pyplot."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any


def is_nan(v: Any) -> bool:
    """Whether ``v`` is a float NaN."""
    return isinstance(v, float) and math.isnan(v)


def is_ok(record: Mapping[str, Any]) -> bool:
    """A case that ran and was not flagged, with its result."""
    return record.get("status") == "ok" and record.get("result") is not None


def ok_records(records: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The records that :func:`is_ok` (those the reports average)."""
    return [r for r in records if is_ok(r)]


def write_csv(path: Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    """Write ``rows`` to ``path`` as CSV: every key of any row is a column (first seen
    first), missing cells and NaN are empty. Returns ``path``."""
    cols: dict[str, None] = {}
    for r in rows:
        cols.update(dict.fromkeys(r))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(cols), restval="", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if is_nan(v) else v) for k, v in r.items()})
    path.write_text(buf.getvalue(), encoding="utf-8")
    return path


def cell(v: Any, fmt: str = "{:.2f}") -> str:
    """A Markdown table cell: ``v`` formatted with ``fmt``, "–" for None or NaN."""
    if v is None or is_nan(v):
        return "–"
    return fmt.format(v)


class _Headless:
    """``pyplot``'s ``subplots`` and ``close`` on figures of their own Agg canvas
    (:func:`gbp_gtsam.viz.figure`): writing a study's figures leaves the user's matplotlib
    backend and pyplot's figures alone."""

    @staticmethod
    def subplots(*args: Any, figsize: tuple[float, float] | None = None,
                 **kwargs: Any) -> tuple[Any, Any]:
        from gbp_gtsam.viz import figure

        fig = figure(figsize=figsize)
        return fig, fig.subplots(*args, **kwargs)

    @staticmethod
    def close(fig: Any) -> None:
        """Nothing to close: the figure is not in pyplot."""


def pyplot() -> Any:
    """What the report writers draw with: ``subplots`` and ``close`` as in pyplot, headless
    (the backend untouched)."""
    return _Headless()
