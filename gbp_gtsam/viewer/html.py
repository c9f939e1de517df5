"""Writing the self-contained ``view.html`` (script, style and data inlined; no network)."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

from gbp_gtsam.viewer.data import ViewOptions, build_view_data, check_format, run_meta

_DATA_MARK = "/*@VIEW_DATA@*/"
_SCRIPT_MARK = "/*@VIEW_SCRIPT@*/"
_STYLE_MARK = "/*@VIEW_STYLE@*/"


def _static(name: str) -> str:
    return (resources.files("gbp_gtsam.viewer") / "static" / name).read_text(encoding="utf-8")


def data_json(data: dict[str, Any]) -> str:
    """The view data as compact JSON text (``allow_nan=False``: NaN is a bug upstream)."""
    return json.dumps(data, separators=(",", ":"), allow_nan=False)


def render_html(data: dict[str, Any] | str, title: str = "gbp_gtsam run") -> str:
    """The viewer page with ``data`` (dict, or its JSON text) inlined."""
    text = data if isinstance(data, str) else data_json(data)
    # inside <script type="application/json"> only "</" could end the element early
    text = text.replace("</", "<\\/")
    page = _static("viewer.html")
    parts = {
        _STYLE_MARK: _static("viewer.css"),
        _SCRIPT_MARK: _static("viewer.js"),
        _DATA_MARK: text,
    }
    for mark in parts:
        if page.count(mark) != 1:
            raise RuntimeError(f"viewer.html template must contain {mark} exactly once")
    esc = title.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    page = page.replace("@TITLE@", esc)
    out, pos = [], 0
    for at, mark in sorted((page.index(m), m) for m in parts):
        out += [page[pos:at], parts[mark]]
        pos = at + len(mark)
    out.append(page[pos:])
    return "".join(out)


def write_view(
    out: str | Path, data: dict[str, Any], *, json_name: str | None = "view_data.json"
) -> tuple[Path, Path | None]:
    """Write ``view.html`` (and ``view_data.json`` unless ``json_name`` is None) into ``out``.

    Returns the paths written. Files are written next to their final name, then renamed,
    so an interrupted write never leaves a half file under the final name.
    """
    check_format(data)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    text = data_json(data)
    meta = data.get("meta", {})
    title = " ".join(
        str(meta[k]) for k in ("scenario", "mode", "planner") if meta.get(k) is not None
    )
    jpath = None
    if json_name:
        jpath = out / json_name
        _atomic_write(jpath, text)
    hpath = out / "view.html"
    _atomic_write(
        hpath, render_html(text, f"gbp_gtsam viewer: {title}" if title else "gbp_gtsam viewer")
    )
    return hpath, jpath


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def write_run_view(
    out: str | Path,
    scenario: Any,
    rec: Any,
    metrics: dict[str, Any],
    options: ViewOptions | None = None,
) -> tuple[Path, Path | None]:
    """``view.html`` and ``view_data.json`` of a finished run (called by ``write_results``)."""
    data = build_view_data(
        rec,
        scenario.map,
        metrics,
        planner=scenario.planner,
        meta=run_meta(metrics),
        options=options or ViewOptions(),
    )
    return write_view(out, data)
