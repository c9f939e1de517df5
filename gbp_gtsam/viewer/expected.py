"""What the viewer page should draw at a time, computed from a run's own files.

The browser tests and ``benchmarks/bench_viewer.py --run DIR`` compare the page's
``window.viewerState`` with this; a notebook can use it to read a run at a time the same way
the page does (the last recorded timestep at or before ``t``, the stored frame at or before it).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gbp_gtsam.viewer.data import load_view_data


def trajectory_rows(folder: str | Path) -> np.ndarray:
    """``trajectories.csv`` of a results folder as ``(n, 6)`` rows ``t, rid, x, y, vx, vy``."""
    rows: np.ndarray = np.loadtxt(
        Path(folder) / "trajectories.csv", delimiter=",", skiprows=1, ndmin=2
    )
    return rows


def expected_state(folder: str | Path, t: float, rows: np.ndarray | None = None) -> dict[str, Any]:
    """The page's state at time ``t`` (s) from the run's files: ``time``, ``timeIndex``,
    ``robotsPresent``, ``linksDrawn``/``linksUp``/``linksDown`` (links between present
    robots), ``radioOff``, ``horizonsDrawn``, and ``rows`` (per robot id its trajectory row).
    ``rows``: :func:`trajectory_rows` of the folder, when already loaded."""
    rows = trajectory_rows(folder) if rows is None else rows
    times = np.unique(rows[:, 0])
    i = int(np.searchsorted(times, t + 1e-9) - 1)
    now = rows[np.isclose(rows[:, 0], times[i])]
    present = set(now[:, 1].astype(int).tolist())
    v = load_view_data(folder)
    f = int(np.searchsorted(v.frame_index, i, side="right") - 1)
    if v.links is None:
        raise ValueError(f"{folder}: its view data has no links (not recorded)")
    pairs, up, off = v.links[f]
    both = np.array([a in present and b in present for a, b in pairs.tolist()], dtype=bool)
    ids, _ = v.horizons[f]
    return {
        "time": float(times[i]),
        "timeIndex": i,
        "robotsPresent": len(present),
        "linksDrawn": int(np.sum(both)),
        "linksUp": int(np.sum(up[both])) if both.size else 0,
        "linksDown": int(np.sum(~up[both])) if both.size else 0,
        "radioOff": len(present & set(off.tolist())),
        "horizonsDrawn": len(present & set(ids.tolist())),
        "rows": {int(r[1]): r for r in now},
    }
