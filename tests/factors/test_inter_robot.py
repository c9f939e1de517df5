import gtsam
import numpy as np
import pytest

from gbp_gtsam.factors import InterRobotFactor
from gbp_gtsam.testing import (
    assert_jacobians_match,
    assert_kernel_matches_custom_factor,
    assert_kernel_shapes,
)

BATCHES = (1, 7, 1000)  # one instance, a few, a planner-sized batch


def _pairs(rng, n, spread=3.0):
    return rng.normal(size=(n, 4)) * [spread, spread, 1, 1], rng.normal(size=(n, 4)) * [
        spread,
        spread,
        1,
        1,
    ]


@pytest.mark.parametrize("batch", BATCHES)
def test_shapes(batch):
    rng = np.random.default_rng(batch)
    xa, xb = _pairs(rng, batch)
    assert_kernel_shapes(InterRobotFactor(), (xa, xb), {"d_safe": rng.uniform(1, 5, batch)})


def test_measurement_jacobian_and_skip():
    rng = np.random.default_rng(0)
    kind = InterRobotFactor()
    xa, xb = _pairs(rng, 500)
    d_safe = rng.uniform(1.0, 6.0, 500)
    params = {"d_safe": d_safe}
    dist = np.linalg.norm(xa[:, :2] - xb[:, :2], axis=1)
    e, (ja, jb) = kind.error((xa, xb), params)
    np.testing.assert_allclose(e[:, 0], np.where(dist < d_safe, 1 - dist / d_safe, 0.0))
    np.testing.assert_array_equal(kind.skip((xa, xb), params), dist >= d_safe)
    ok = np.abs(dist - d_safe) > 1e-4
    assert_jacobians_match(kind, (xa[ok], xb[ok]), {"d_safe": d_safe[ok]}, rtol=1e-7, atol=1e-7)
    assert np.all(ja[:, :, 2:] == 0) and np.all(jb[:, :, 2:] == 0)
    lin = kind.linearize((xa, xb), params)
    np.testing.assert_array_equal(lin.active, dist < d_safe)


def test_custom_factor_matches_kernel():
    rng = np.random.default_rng(1)
    xa, xb = _pairs(rng, 30, spread=1.0)
    params = {"d_safe": np.full(30, 2.2)}
    assert_kernel_matches_custom_factor(InterRobotFactor(), (xa, xb), params, skipped_are_zero=True)


def test_coincident_positions_are_finite_and_documented():
    kind = InterRobotFactor()
    p = np.array([[1.0, 2.0]])
    xa = np.concatenate([p, [[1.0, 0.0]]], axis=1)
    xb = np.concatenate([p, [[0.0, 1.0]]], axis=1)
    params = {"d_safe": np.array([2.0])}
    e, (ja, jb) = kind.error((xa, xb), params)
    assert e[0, 0] == 1.0
    u = np.array([1.0, -1.0]) / np.sqrt(2)  # relative velocity direction
    np.testing.assert_allclose(ja[0, 0, :2], -u / 2.0)
    np.testing.assert_allclose(jb[0, 0, :2], u / 2.0)
    # the mirrored copy (b, a) gives the same Jacobians per robot
    _, (jb2, ja2) = kind.error((xb, xa), params)
    np.testing.assert_allclose(ja2, ja)
    np.testing.assert_allclose(jb2, jb)
    # equal velocities too: +x fallback, still finite through GTSAM
    same = np.array([1.0, 2.0, 0.5, 0.5])
    _, (ja, _) = kind.error((same[None], same[None]), params)
    np.testing.assert_allclose(ja[0, 0], [-0.5, 0, 0, 0])
    f = kind.custom_factor([gtsam.symbol("a", 1), gtsam.symbol("b", 1)], d_safe=2.0)
    v = gtsam.Values()
    v.insert(gtsam.symbol("a", 1), same)
    v.insert(gtsam.symbol("b", 1), same)
    A, b = f.linearize(v).jacobian()
    assert np.all(np.isfinite(A)) and np.all(np.isfinite(b))


def test_gauss_newton_step_separates_robots():
    kind = InterRobotFactor()
    xa = np.array([[0.0, 0.0, 0, 0]])
    xb = np.array([[1.0, 0.5, 0, 0]])
    params = {"d_safe": np.array([4.4])}
    lin = kind.linearize((xa, xb), params)
    step = np.linalg.lstsq(lin.lam[0], lin.eta[0] - lin.lam[0] @ np.r_[xa[0], xb[0]], rcond=None)[0]
    before = np.linalg.norm(xa[0, :2] - xb[0, :2])
    after = np.linalg.norm(xa[0, :2] + step[:2] - xb[0, :2] - step[4:6])
    assert after > before


def test_safety_distance():
    assert InterRobotFactor.safety_distance(1.0) == pytest.approx(2.2)
    assert InterRobotFactor.safety_distance(1.0, 3.0, multiplier=4.0) == pytest.approx(8.0)
    np.testing.assert_allclose(InterRobotFactor.safety_distance(np.array([1.0, 2.0])), [2.2, 4.4])


def test_nonpositive_d_safe_rejected():
    kind = InterRobotFactor()
    x = np.zeros((1, 4))
    with pytest.raises(ValueError, match="d_safe"):
        kind.error((x, x), {"d_safe": np.array([0.0])})


def test_at_exactly_d_safe_the_factor_is_skipped_with_zero_jacobian():
    kind = InterRobotFactor()
    xa = np.array([[0.0, 0.0, 0.0, 0.0]])
    xb = np.array([[1.3, 0.7, 0.0, 0.0]])
    d = float(np.linalg.norm(xb[0, :2]))
    params = {"d_safe": np.array([d])}
    e, (ja, jb) = kind.error((xa, xb), params)
    assert e[0, 0] == 0.0 and np.all(ja == 0) and np.all(jb == 0)
    assert kind.skip((xa, xb), params)[0]
