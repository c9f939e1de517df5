"""The parallel offset of a path (``offset_path``) and the right normal (``right_of``)."""

from __future__ import annotations

import numpy as np
import pytest

from gbp_gtsam.scenarios.world import offset_path, right_of


def _right(d: np.ndarray) -> np.ndarray:
    return np.array([d[1], -d[0]])


def test_right_of_is_the_right_normal():
    np.testing.assert_array_equal(right_of(np.array([1.0, 0.0])), [0, -1])  # east: south
    np.testing.assert_array_equal(right_of([[0, 1], [-1, 0]]), [[1, 0], [0, 1]])


def test_offset_of_a_straight_line_and_a_right_angle_turn():
    # east, then north (a left turn): the right normals are (0, -1) then (1, 0)
    path = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    np.testing.assert_allclose(offset_path(path, 2.0), [[0, -2], [12, -2], [12, 10]])
    np.testing.assert_allclose(offset_path(path, -1.5), [[0, 1.5], [8.5, 1.5], [8.5, 10]])
    np.testing.assert_allclose(offset_path(path[:2], 3.0), [[0, -3], [10, -3]])
    np.testing.assert_array_equal(offset_path(path, 0.0), path)


def test_offset_segments_are_parallel_at_the_offset_distance():
    rng = np.random.default_rng(4)
    for _ in range(20):
        ang = np.cumsum(rng.uniform(-2.0, 2.0, 5))  # turns of less than ~115 degrees
        steps = rng.uniform(1.0, 5.0, 5)[:, None] * np.stack([np.cos(ang), np.sin(ang)], 1)
        path = np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])
        o = float(rng.uniform(-2.0, 2.0))
        moved = offset_path(path, o)
        for k in range(len(path) - 1):
            d = (path[k + 1] - path[k]) / np.linalg.norm(path[k + 1] - path[k])
            e = moved[k + 1] - moved[k]
            assert abs(d[0] * e[1] - d[1] * e[0]) < 1e-9  # parallel
            for q in (moved[k], moved[k + 1]):  # both ends o to the right of the old line
                np.testing.assert_allclose((q - path[k]) @ _right(d), o, atol=1e-9)


@pytest.mark.parametrize(
    "path, match",
    [
        (np.zeros((1, 2)), "expected a polyline"),
        (np.zeros((3, 3)), "expected a polyline"),
        (np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]), "segment 0 has zero length"),
        (np.array([[0.0, 0.0], [5.0, 0.0], [1.0, 0.0]]), "turns back on itself"),
    ],
)
def test_offset_refuses_paths_without_an_offset(path, match):
    with pytest.raises(ValueError, match=match):
        offset_path(path, 1.0)
