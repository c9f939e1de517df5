"""Maps and polyline helpers shared by the planners' tests."""

from __future__ import annotations

import itertools

import numpy as np

from gbp_gtsam.scenarios.world import Map

COMPLEX = Map.complex()
JUNCTION = Map.junction()
CIRCLE = Map.open(
    (-60, 60, -60, 60),
    polygons=[
        [(-5, -5), (5, -5), (5, 5), (-5, 5)],
        [(20, 10), (30, 15), (22, 25)],
        [(-25, 15), (-15, 20), (-20, 30), (-30, 25)],
    ],
)


def dense(path: np.ndarray, spacing: float = 0.05) -> np.ndarray:
    """The polyline ``path`` sampled at most ``spacing`` m apart (its vertices included)."""
    pts = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / spacing)) + 1)
        pts.append(a + np.linspace(0, 1, n)[1:, None] * (b - a))
    return np.concatenate(pts)


def min_distance_between(p: np.ndarray, q: np.ndarray) -> float:
    """Smallest distance (m) between two polylines, sampled 0.1 m apart."""
    a, b = dense(p, 0.1), dense(q, 0.1)
    return float(np.min(np.linalg.norm(a[:, None] - b[None], axis=2)))
