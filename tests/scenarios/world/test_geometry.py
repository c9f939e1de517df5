"""Distance primitives against closed forms and dense sampling."""

from __future__ import annotations

import numpy as np
import pytest

from gbp_gtsam.scenarios.world import (
    box_depth,
    box_distance,
    point_segment_distance,
    points_in_polygon,
    polygon_distance,
    segment_box_distance,
    segment_segment_distance,
)
from gbp_gtsam.scenarios.world.geometry import CHUNK, as_points, chunked, merge_cells


@pytest.fixture(scope="module")
def rng() -> np.random.Generator:
    return np.random.default_rng(11)


def _sampled(a: np.ndarray, b: np.ndarray, n: int = 2001) -> np.ndarray:
    """``(k, n, 2)`` points along each segment ``a_k b_k``."""
    t = np.linspace(0.0, 1.0, n)[None, :, None]
    return a[:, None] + t * (b - a)[:, None]


def test_point_segment_distance_matches_dense_sampling(rng):
    p = rng.uniform(-5, 5, size=(200, 2))
    a, b = rng.uniform(-4, 4, size=(7, 2)), rng.uniform(-4, 4, size=(7, 2))
    d = point_segment_distance(p, a, b)
    assert d.shape == (200, 7)
    along = _sampled(a, b)  # (7, n, 2)
    brute = np.linalg.norm(p[:, None, None] - along[None], axis=3).min(axis=2)
    spacing = np.linalg.norm(b - a, axis=1) / 2000
    assert np.all(d <= brute + 1e-12) and np.all(d >= brute - spacing / 2 - 1e-12)
    # a degenerate segment is its point; a point on a segment is at distance 0
    np.testing.assert_allclose(point_segment_distance(p, a[:1], a[:1])[:, 0],
                               np.linalg.norm(p - a[0], axis=1))
    mid = (a + b) / 2
    np.testing.assert_allclose(np.diag(point_segment_distance(mid, a, b)), 0.0, atol=1e-12)


def test_segment_segment_distance():
    a, b = np.array([[-1.0, 0.0], [0.0, 2.0]]), np.array([[1.0, 0.0], [3.0, 2.0]])
    c, d = np.array([[0.0, -1.0], [5.0, 0.0]]), np.array([[0.0, 1.0], [5.0, 4.0]])
    np.testing.assert_allclose(
        segment_segment_distance(a, b, c, d),
        [[0.0, 4.0], [1.0, 2.0]],  # crossing; to an end point; parallel 1 m apart
    )


def test_segment_segment_distance_matches_dense_sampling(rng):
    a, b = rng.uniform(-3, 3, size=(40, 2)), rng.uniform(-3, 3, size=(40, 2))
    c, d = rng.uniform(-3, 3, size=(9, 2)), rng.uniform(-3, 3, size=(9, 2))
    exact = segment_segment_distance(a, b, c, d)
    assert exact.shape == (40, 9)
    pts = _sampled(a, b, 801).reshape(-1, 2)
    brute = point_segment_distance(pts, c, d).reshape(40, 801, 9).min(axis=1)
    spacing = np.linalg.norm(b - a, axis=1)[:, None] / 800
    assert np.all(exact <= brute + 1e-12) and np.all(exact >= brute - spacing / 2 - 1e-12)


def test_box_distance_and_depth_closed_forms():
    boxes = np.array([[0.0, 2.0, -1.0, 1.0], [5.0, 6.0, 5.0, 6.0]])
    p = np.array([[1.0, 0.0], [1.0, 0.8], [3.0, 0.0], [3.0, 4.0], [2.0, 1.0], [5.5, 5.5]])
    np.testing.assert_allclose(
        box_distance(p, boxes)[:, 0], [0.0, 0.0, 1.0, np.hypot(1.0, 3.0), 0.0, np.hypot(3.5, 4.5)]
    )
    np.testing.assert_allclose(box_depth(p, boxes)[:, 0], [1.0, 0.2, -1.0, -3.0, 0.0, -4.5])
    assert box_distance(p, boxes).shape == box_depth(p, boxes).shape == (6, 2)
    assert box_distance(p, boxes[1])[5, 0] == 0.0  # one box (4,) is one row of boxes


def test_segment_box_distance_matches_dense_sampling(rng):
    boxes = np.array([[0.0, 2.0, -1.0, 1.0], [-3.0, -2.5, 0.0, 4.0]])
    a = rng.uniform(-5, 5, size=(300, 2))
    b = a + rng.normal(scale=2.0, size=a.shape)
    b[:5, 0] = a[:5, 0]  # vertical segments
    b[5:10, 1] = a[5:10, 1]  # horizontal ones
    b[10] = a[10]  # a point
    exact = segment_box_distance(a, b, boxes)
    pts = _sampled(a, b, 1001).reshape(-1, 2)
    brute = box_distance(pts, boxes).reshape(300, 1001, 2).min(axis=1)
    spacing = np.linalg.norm(b - a, axis=1)[:, None] / 1000
    hits = brute <= 0
    assert hits.any() and (~hits).any()
    np.testing.assert_array_equal(exact[hits], 0.0)
    assert np.all(exact <= brute + 1e-12) and np.all(exact >= brute - spacing / 2 - 1e-12)


def test_points_in_polygon_and_polygon_distance():
    ell = np.array([(0, 0), (4, 0), (4, 1), (1, 1), (1, 4), (0, 4)], float)  # an L (concave)
    p = np.array([[0.5, 0.5], [3.0, 0.5], [0.5, 3.0], [2.0, 2.0], [5.0, 0.5], [-1.0, 2.0]])
    np.testing.assert_array_equal(points_in_polygon(p, ell), [1, 1, 1, 0, 0, 0])
    np.testing.assert_array_equal(points_in_polygon(p, ell[::-1]), [1, 1, 1, 0, 0, 0])
    np.testing.assert_allclose(polygon_distance(p, ell), [0, 0, 0, 1, 1, 1])
    square = np.array([(-1, 0), (3, 0), (3, 2), (-1, 2)], float)
    q = np.random.default_rng(2).uniform(-4, 6, size=(500, 2))
    np.testing.assert_allclose(
        polygon_distance(q, square), box_distance(q, [-1, 3, 0, 2])[:, 0], atol=1e-12
    )


def test_chunked_equals_one_call():
    calls: list[int] = []

    def f(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        calls.append(len(x))
        return x[:, 0] * 2 + y[:, 1]

    x = np.arange(2 * (2 * CHUNK + 5), dtype=float).reshape(-1, 2)
    y = x[::-1].copy()
    np.testing.assert_array_equal(chunked(f, x, y), x[:, 0] * 2 + y[:, 1])
    assert calls == [CHUNK, CHUNK, 5]
    calls.clear()
    np.testing.assert_array_equal(chunked(f, x[:3], y[:3]), x[:3, 0] * 2 + y[:3, 1])
    assert calls == [3]


def test_as_points():
    np.testing.assert_array_equal(as_points([1, 2]), [[1.0, 2.0]])
    assert as_points(np.zeros((5, 2), int)).dtype == float
    for bad in (np.zeros((2, 3)), np.zeros((1, 1, 2))):
        with pytest.raises(ValueError, match="shape \\(n, 2\\)"):
            as_points(bad)
    with pytest.raises(ValueError):
        as_points(np.zeros(3))


def test_merge_cells_covers_exactly_the_true_cells():
    solid = np.array(
        [
            [1, 1, 0, 1],
            [1, 1, 0, 1],
            [0, 0, 0, 1],
            [1, 0, 1, 1],
        ],
        bool,
    )
    xs = np.array([0.0, 1.0, 3.0, 4.0, 6.0])  # ascending column boundaries
    ys = np.array([8.0, 6.0, 5.0, 2.0, 0.0])  # descending row boundaries
    boxes = merge_cells(solid, xs, ys)
    # the 2x2 block, the right column's rows 0-2 (one run in three rows), row 3's two runs
    expected = [[0, 3, 5, 8], [4, 6, 2, 8], [0, 1, 0, 2], [3, 6, 0, 2]]
    assert sorted(map(tuple, boxes.tolist())) == sorted(map(tuple, expected))
    assert boxes.tolist() == sorted(boxes.tolist())
    # every cell centre is in a box iff it is solid
    cx, cy = (xs[:-1] + xs[1:]) / 2, (ys[:-1] + ys[1:]) / 2
    gx, gy = np.meshgrid(cx, cy)
    inside = (box_distance(np.column_stack([gx.ravel(), gy.ravel()]), boxes) == 0).any(axis=1)
    np.testing.assert_array_equal(inside.reshape(solid.shape), solid)
    assert merge_cells(np.zeros((2, 2), bool), xs[:3], ys[:3]).shape == (0, 4)
