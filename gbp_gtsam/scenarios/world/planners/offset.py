"""Parallel offset of a global path: a robot keeps a fixed lateral place in its lane.

The paper's simulator (magics) spawns each junction robot at a random point across its
lane's width and gives it waypoints at the same place across the lanes it turns into
(``projection-strategy: identity``), so robots of one lane do not all follow one line.
:func:`offset_path` gives the same path for a polyline: every segment moved sideways by
``offset`` (positive: to the right of the direction of travel), corners at the meeting
points of the moved segments (a mitre), so a turn keeps its place in both lanes.
"""

from __future__ import annotations

import numpy as np

from gbp_gtsam.scenarios.world.geometry import right_of as right_of  # (re-exported: its old home)

Array = np.ndarray

#: a corner sharper than this (cosine of the turn, -1 = reversal) has no finite mitre
_MIN_MITRE = 1e-6


def offset_path(path: Array, offset: float) -> Array:
    """The polyline ``path`` ``(m, 2)`` (m) moved ``offset`` m to the right of travel.

    Each segment moves along its right normal ``(d_y, -d_x)``; an interior point moves to
    the meeting point of its two moved segments, ``p + offset (n_a + n_b) / (1 + n_a · n_b)``
    (on a straight run: ``p + offset n``; at a right angle: ``p + offset (n_a + n_b)``).

    Raises:
        ValueError: fewer than two points, a zero-length segment or a U-turn (no mitre).
    """
    p = np.asarray(path, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
        raise ValueError(f"offset_path: expected a polyline (m >= 2, 2), got shape {p.shape}")
    d = np.diff(p, axis=0)
    length = np.linalg.norm(d, axis=1)
    if np.any(length <= 0.0):
        k = int(np.flatnonzero(length <= 0.0)[0])
        raise ValueError(f"offset_path: segment {k} has zero length at {p[k].tolist()}")
    n = right_of(d / length[:, None])
    cos = np.einsum("ij,ij->i", n[:-1], n[1:])
    if np.any(1.0 + cos < _MIN_MITRE):
        k = int(np.flatnonzero(1.0 + cos < _MIN_MITRE)[0]) + 1
        raise ValueError(f"offset_path: the path turns back on itself at {p[k].tolist()}")
    shift = np.empty_like(p)
    shift[0], shift[-1] = n[0], n[-1]
    shift[1:-1] = (n[:-1] + n[1:]) / (1.0 + cos)[:, None]
    moved: Array = p + offset * shift
    return moved
