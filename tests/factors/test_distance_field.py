import cv2
import numpy as np
import pytest

from gbp_gtsam.factors import DistanceField

RES = 0.1  # metres per pixel
EXTENT = (0.0, 10.0, 0.0, 10.0)


def _grid_centres(n: int) -> tuple[np.ndarray, np.ndarray]:
    c = (np.arange(n) + 0.5) * RES
    return np.meshgrid(c, EXTENT[3] - c)  # X, Y; row 0 at the top


def _square_sdf(p, lo, hi):
    """Exact signed distance to the axis-aligned square [lo, hi]^2."""
    c = (lo + hi) / 2
    half = (hi - lo) / 2
    q = np.abs(p - c) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(np.max(q, axis=1), 0.0)
    return outside + inside


@pytest.fixture
def square_field():
    X, Y = _grid_centres(100)
    occ = (X > 4) & (X < 6) & (Y > 4) & (Y < 6)  # pixels [40, 60) in both axes
    return DistanceField.from_occupancy(occ, EXTENT, outside="clamp")


def test_square_obstacle_distance_within_a_pixel(square_field):
    rng = np.random.default_rng(0)
    # stay nearer to the square than to the border (clamp: the border is no obstacle)
    p = rng.uniform(2.5, 7.5, size=(2000, 2))
    d = square_field.distance(p)
    np.testing.assert_allclose(d, _square_sdf(p, 4.0, 6.0), atol=RES)
    # along the axis through the centre the half-pixel convention is exact
    pts = np.array([[7.0, 5.05], [6.0, 5.05], [5.05, 5.05], [4.5, 5.05], [3.0, 5.05]])
    np.testing.assert_allclose(square_field.distance(pts), [1.0, 0.0, -0.95, -0.5, 1.0], atol=1e-9)


def test_disc_distance_and_sign():
    rng = np.random.default_rng(1)
    X, Y = _grid_centres(100)
    centre, radius = np.array([5.0, 5.0]), 2.0
    occ = np.hypot(X - 5, Y - 5) <= radius
    field = DistanceField.from_occupancy(occ, EXTENT, outside="clamp")
    p = rng.uniform(1.5, 8.5, size=(2000, 2))
    exact = np.linalg.norm(p - centre, axis=1) - radius
    d = field.distance(p)
    np.testing.assert_allclose(d, exact, atol=RES)
    assert np.all(d[exact > RES] > 0) and np.all(d[exact < -RES] < 0)


def test_gradient_matches_finite_differences_of_distance(square_field):
    rng = np.random.default_rng(2)
    p = rng.uniform(0.3, 9.7, size=(500, 2))
    # keep away from cell edges (the bilinear gradient jumps there): pixel centres
    # sit at (k + 0.5) RES, so cell edges in the interpolant are at multiples of RES + RES/2
    frac = (p / RES - 0.5) % 1.0
    p = p[np.all((frac > 0.01) & (frac < 0.99), axis=1)]
    eps = 1e-5
    fd = np.stack(
        [
            (square_field.distance(p + [eps, 0]) - square_field.distance(p - [eps, 0])) / (2 * eps),
            (square_field.distance(p + [0, eps]) - square_field.distance(p - [0, eps])) / (2 * eps),
        ],
        axis=1,
    )
    np.testing.assert_allclose(square_field.gradient(p), fd, atol=1e-6)
    # far from the square the gradient is the unit direction away from it
    q = np.array([[8.0, 5.03], [5.03, 1.5]])
    np.testing.assert_allclose(square_field.gradient(q), [[1, 0], [0, -1]], atol=1e-6)


def test_outside_policy_obstacle_is_continuous_and_points_inward():
    occ = np.zeros((50, 50), dtype=bool)
    field = DistanceField.from_occupancy(occ, (-2.5, 2.5, -2.5, 2.5))  # outside = obstacle
    inner = field.distance(np.array([[2.5 - 1e-9, 0.03], [0.03, -2.5 + 1e-9]]))
    np.testing.assert_allclose(inner, 0.0, atol=1e-6)
    out = np.array([[3.5, 0.0], [0.0, -4.0], [3.5, 3.5]])
    np.testing.assert_allclose(field.distance(out), [-1.0, -1.5, -np.sqrt(2)], atol=1e-12)
    np.testing.assert_allclose(
        field.gradient(out), [[-1, 0], [0, 1], [-np.sqrt(0.5), -np.sqrt(0.5)]], atol=1e-12
    )
    # the border is an obstacle for points inside too: distance to the nearest edge
    np.testing.assert_allclose(field.distance(np.array([[1.53, 0.03]])), 0.97, atol=0.05)


def test_outside_policy_clamp():
    X, Y = _grid_centres(100)
    occ = (X > 4) & (X < 6) & (Y > 4) & (Y < 6)
    field = DistanceField.from_occupancy(occ, EXTENT, outside="clamp")
    far = np.array([[12.0, 5.05], [-3.0, 5.05]])
    edge = np.array([[10.0, 5.05], [0.0, 5.05]])
    np.testing.assert_allclose(field.distance(far), field.distance(edge))
    np.testing.assert_allclose(field.gradient(far)[:, 0], 0.0)


def test_empty_map_is_far_everywhere():
    field = DistanceField.from_occupancy(np.zeros((20, 20), bool), (0, 2, 0, 2), outside="clamp")
    d = field.distance(np.array([[1.0, 1.0], [0.1, 1.9]]))
    assert np.all(d > np.hypot(2, 2))
    np.testing.assert_allclose(field.gradient(np.array([[1.0, 1.0]])), 0.0)


def test_non_square_pixels_rejected():
    with pytest.raises(ValueError, match="non-square pixels"):
        DistanceField.from_occupancy(np.zeros((10, 20), bool), (0, 10, 0, 10))
    with pytest.raises(ValueError, match="extent"):
        DistanceField.from_occupancy(np.zeros((10, 10), bool), (0, -1, 0, 1))


def test_from_image_round_trip(tmp_path):
    X, Y = _grid_centres(100)
    occ = (X > 4) & (X < 6) & (Y > 4) & (Y < 6)
    grey = np.where(occ, 0, 255).astype(np.uint8)
    path = tmp_path / "map.png"
    assert cv2.imwrite(str(path), grey)
    field = DistanceField.from_image(path, EXTENT, threshold=0.5, outside="clamp")
    ref = DistanceField.from_occupancy(occ, EXTENT, outside="clamp")
    # float32 transform, multithreaded in OpenCV: equal to ~1e-7 relative, not bitwise
    np.testing.assert_allclose(field.grid, ref.grid, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(field.image, grey / 255.0)


def test_from_image_errors_name_the_file(tmp_path):
    missing = tmp_path / "nope.png"
    with pytest.raises(FileNotFoundError, match="nope.png"):
        DistanceField.from_image(missing, EXTENT)
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not an image")
    with pytest.raises(ValueError, match="junk.png"):
        DistanceField.from_image(junk, EXTENT)


def test_field_is_read_only(square_field):
    with pytest.raises(ValueError):
        square_field.grid[0, 0] = 1.0
