import numpy as np
import pytest

from gbp_gtsam.factors import DistanceField, ObstacleFactor
from gbp_gtsam.testing import (
    assert_fast_path_matches,
    assert_jacobians_match,
    assert_kernel_matches_custom_factor,
    assert_kernel_shapes,
    numerical_jacobians,
)

BATCHES = (1, 7, 1000)  # one instance, a few, a planner-sized batch

RES = 0.1


@pytest.fixture(scope="module")
def field():
    c = (np.arange(100) + 0.5) * RES
    X, Y = np.meshgrid(c - 5.0, 5.0 - c)  # centred world, 10 m wide
    occ = np.hypot(X - 1.0, Y + 0.5) <= 1.5
    return DistanceField.from_occupancy(occ, (-5.0, 5.0, -5.0, 5.0), blur=0.5)


def _states(rng, n, lo=-4.5, hi=4.5):
    return np.concatenate([rng.uniform(lo, hi, (n, 2)), rng.normal(size=(n, 2))], axis=1)


@pytest.mark.parametrize("mode", ["sdf", "gbpplanner"])
@pytest.mark.parametrize("batch", BATCHES)
def test_shapes(field, mode, batch):
    rng = np.random.default_rng(batch)
    assert_kernel_shapes(ObstacleFactor(field, mode=mode), (_states(rng, batch),), {})


def test_measurement_matches_definition_and_skip(field):
    rng = np.random.default_rng(0)
    kind = ObstacleFactor(field, d_o=1.5)
    x = _states(rng, 400)
    sdf = field.distance(x[:, :2])
    e, _ = kind.error((x,), {})
    np.testing.assert_allclose(e[:, 0], np.maximum(0.0, 1.0 - sdf / 1.5))
    np.testing.assert_array_equal(kind.skip((x,), {}), sdf >= 1.5)
    lin = kind.linearize((x,), {})
    assert np.all(lin.lam[sdf >= 1.5] == 0) and np.all(lin.lam[sdf < 1.4].any(axis=(1, 2)))
    # on the disc boundary h = 1 (within a pixel), inside h > 1
    bnd = np.array([[1.0 + 1.5, -0.5, 0, 0], [1.0, -0.5 + 1.5, 0, 0]])
    np.testing.assert_allclose(kind.error((bnd,), {})[0][:, 0], 1.0, atol=RES / 1.5)
    assert kind.error((np.array([[1.0, -0.5, 0, 0]]),), {})[0][0, 0] > 1.9


def test_offset_measures_the_distance_from_a_robots_edge(field):
    """offset = r: h = max(0, 1 - (sdf - r) / d_o), active within d_o of a disc of radius r."""
    rng = np.random.default_rng(3)
    r = 0.7
    kind = ObstacleFactor(field, d_o=1.5, offset=r)
    x = _states(rng, 400)
    sdf = field.distance(x[:, :2])
    e, (j,) = kind.error((x,), {})
    np.testing.assert_allclose(e[:, 0], np.maximum(0.0, 1.0 - (sdf - r) / 1.5))
    np.testing.assert_array_equal(kind.skip((x,), {}), sdf - r >= 1.5)
    (j0,) = ObstacleFactor(field, d_o=1.5).error((x,), {})[1]
    both = (sdf < 1.5) & (sdf - r < 1.5)
    np.testing.assert_allclose(j[both], j0[both])  # the same gradient where both are active
    with pytest.raises(ValueError, match="offset"):
        ObstacleFactor(field, offset=-1.0)


def test_sdf_jacobian_against_finite_differences(field):
    rng = np.random.default_rng(1)
    kind = ObstacleFactor(field, d_o=1.5)
    x = _states(rng, 600)
    frac = (x[:, :2] / RES - 0.5) % 1.0  # stay off the interpolant's cell edges
    sdf = field.distance(x[:, :2])
    ok = np.all((frac > 0.01) & (frac < 0.99), axis=1) & (np.abs(sdf - 1.5) > 1e-3)
    x = x[ok]
    (j,) = kind.error((x,), {})[1]
    assert_jacobians_match(kind, (x,), {}, eps=1e-6, rtol=1e-7, atol=1e-6)
    np.testing.assert_allclose(
        j[:, 0, :2], -field.gradient(x[:, :2]) / 1.5 * (sdf[ok] < 1.5)[:, None]
    )
    assert np.all(j[:, 0, 2:] == 0)


def test_custom_factor_matches_kernel(field):
    rng = np.random.default_rng(2)
    for mode in ("sdf", "gbpplanner"):
        kind = ObstacleFactor(field, mode=mode)
        x = _states(rng, 40, -2.0, 3.0)
        assert_kernel_matches_custom_factor(kind, (x,), {}, skipped_are_zero=True)


def test_gbpplanner_mode_pixel_mapping_and_forward_difference(field):
    rng = np.random.default_rng(3)
    kind = ObstacleFactor(field, mode="gbpplanner")
    W = H = 10.0
    h_img, w_img = field.image.shape
    x = _states(rng, 200, -6.0, 6.0)  # some points outside the image

    def by_hand(p):
        col = np.floor((p[:, 0] + W / 2) * w_img / W).astype(int)
        row = np.floor((-p[:, 1] + H / 2) * h_img / H).astype(int)
        inside = (col >= 0) & (col < w_img) & (row >= 0) & (row < h_img)
        val = np.zeros(len(p))
        val[inside] = 1.0 - field.image[row[inside], col[inside]]
        return val

    e, (j,) = kind.error((x,), {})
    np.testing.assert_allclose(e[:, 0], by_hand(x[:, :2]))
    out = np.any(np.abs(x[:, :2]) > 5.0, axis=1)
    assert out.any() and np.all(e[out, 0] == 0)
    delta = W / w_img
    for k in range(2):
        shifted = x[:, :2].copy()
        shifted[:, k] += delta
        np.testing.assert_allclose(j[:, 0, k], (by_hand(shifted) - by_hand(x[:, :2])) / delta)
    assert kind.skip((x,), {}) is None
    # the image is 1 far from the obstacle and low inside it
    assert field.image[20, 20] > 0.99 and field.image[55, 60] < 0.05


def test_bad_arguments(field):
    with pytest.raises(ValueError, match="mode"):
        ObstacleFactor(field, mode="magic")
    with pytest.raises(ValueError, match="d_o"):
        ObstacleFactor(field, d_o=-1.0)


def test_sdf_mode_at_the_activation_kink():
    field = DistanceField.from_occupancy(np.zeros((50, 50), bool), (-2.5, 2.5, -2.5, 2.5))
    p = np.array([[1.5, 0.03]])  # 1 m from the (obstacle) right border, linear region
    d_o = float(field.distance(p)[0])
    assert d_o == pytest.approx(1.0, abs=1e-6)
    kind = ObstacleFactor(field, d_o=d_o)
    x = np.array([[1.5, 0.03, 0.0, 0.0], [1.5 + 1e-3, 0.03, 0.0, 0.0]])
    e, (j,) = kind.error((x,), {})
    assert e[0, 0] == 0.0 and np.all(j[0] == 0.0) and kind.skip((x,), {})[0]
    # just inside the active zone: the one-sided derivative, -grad/d_o = (+1/d_o, 0)
    np.testing.assert_allclose(j[1, 0], [1.0 / d_o, 0.0, 0.0, 0.0], atol=1e-6)
    assert not kind.skip((x,), {})[1]


@pytest.mark.parametrize("outside", ["obstacle", "clamp"])
@pytest.mark.parametrize("mode", ["sdf", "gbpplanner"])
def test_fast_path_equals_generic_linearize(mode, outside):
    """The engine's batch-last fast path gives linearize()'s potentials bit for bit on
    the factors it is given (the engine passes the ones the skip test keeps), also
    outside the field."""
    c = (np.arange(100) + 0.5) * RES
    X, Y = np.meshgrid(c - 5.0, 5.0 - c)
    fld = DistanceField.from_occupancy(
        np.hypot(X - 1.0, Y + 0.5) <= 1.5, (-5.0, 5.0, -5.0, 5.0), blur=0.5, outside=outside
    )
    kind = ObstacleFactor(fld, d_o=1.5, offset=0.5, mode=mode)
    assert kind.has_linearize_batch_last
    rng = np.random.default_rng(9)
    x = _states(rng, 3000, -6.0, 6.0)
    skip = kind.skip((x,), {})
    if skip is not None:
        assert skip.any() and not skip.all()
        x = x[~skip]
    assert_fast_path_matches(kind, (x,), {})
    # the distance alone (the skip test's) is the lookup's
    np.testing.assert_array_equal(fld.distance(x[:, :2]), fld._lookup(x[:, :2])[0])


def test_fast_path_against_finite_differences(field):
    """λ J Jᵀ and λ J (J x - h) with J the residual's finite differences."""
    rng = np.random.default_rng(10)
    kind = ObstacleFactor(field, d_o=1.5)
    x = _states(rng, 2000)
    frac = (x[:, :2] / RES - 0.5) % 1.0  # off the interpolant's cell edges
    sdf = field.distance(x[:, :2])
    x = x[np.all((frac > 0.01) & (frac < 0.99), axis=1) & (sdf < 1.5 - 1e-3)]
    (J,) = numerical_jacobians(kind, (x,), {})
    J = J[:, 0, :]
    lam_o = 1.0 / kind.sigma**2
    h = kind.residual((x,), {})[:, 0]
    eta, lam, err = kind.linearize_batch_last((x,), {}, np.ascontiguousarray(x.T))
    np.testing.assert_allclose(lam, lam_o * np.einsum("bi,bj->ijb", J, J), rtol=1e-6, atol=1e-3)
    rhs = np.einsum("bi,bi->b", J, x) - h
    np.testing.assert_allclose(eta, lam_o * (J * rhs[:, None]).T, rtol=1e-6, atol=1e-2)
    np.testing.assert_allclose(err, 0.5 * lam_o * h**2, rtol=1e-12)
