import gtsam
import numpy as np
import pytest
import scipy.linalg

from gbp_gtsam.factors import DynamicsFactor
from gbp_gtsam.testing import (
    assert_jacobians_match,
    assert_kernel_matches_custom_factor,
    assert_kernel_shapes,
)

BATCHES = (1, 7, 1000)  # one instance, a few, a planner-sized batch


def _states(rng, batch):
    return rng.normal(size=(batch, 4)), rng.normal(size=(batch, 4)), rng.uniform(0.1, 2.0, batch)


@pytest.mark.parametrize("batch", BATCHES)
def test_shapes(batch):
    rng = np.random.default_rng(batch)
    x0, x1, dt = _states(rng, batch)
    assert_kernel_shapes(DynamicsFactor(), (x0, x1), {"dt": dt})


def test_residual_and_jacobians():
    rng = np.random.default_rng(0)
    x0, x1, dt = _states(rng, 30)
    kind = DynamicsFactor()
    e, (j0, j1) = kind.error((x0, x1), {"dt": dt})
    # residual rows: position first, then velocity
    np.testing.assert_allclose(e[:, :2], x0[:, :2] + dt[:, None] * x0[:, 2:] - x1[:, :2])
    np.testing.assert_allclose(e[:, 2:], x0[:, 2:] - x1[:, 2:])
    assert_jacobians_match(kind, (x0, x1), {"dt": dt}, rtol=1e-7, atol=1e-8)


def _van_loan_covariance(dt: float, sigma: float) -> np.ndarray:
    """Process covariance of white acceleration noise on [p, v], by Van Loan's method."""
    F = np.zeros((4, 4))
    F[0, 2] = F[1, 3] = 1.0
    L = np.zeros((4, 2))
    L[2, 0] = L[3, 1] = 1.0
    Qc = sigma**2 * np.eye(2)
    M = np.zeros((8, 8))
    M[:4, :4] = -F
    M[:4, 4:] = L @ Qc @ L.T
    M[4:, 4:] = F.T
    E = scipy.linalg.expm(M * dt)
    Phi = E[4:, 4:].T
    return Phi @ E[:4, 4:]


@pytest.mark.parametrize("dt", [0.25, 1.0, 1.7])
def test_precision_is_inverse_of_integrated_process_noise(dt):
    sigma = 0.1
    info = DynamicsFactor(sigma=sigma).information({"dt": np.array([dt])}, 1)[0]
    Q = _van_loan_covariance(dt, sigma)
    np.testing.assert_allclose(info @ Q, np.eye(4), atol=1e-9)
    # the 12/dt^3 block sits on the position rows (x, y) of the residual
    np.testing.assert_allclose(np.diag(info)[:2], 12 / dt**3 / sigma**2)
    np.testing.assert_allclose(np.diag(info)[2:], 4 / dt / sigma**2)


def test_custom_factor_matches_kernel_and_hand_error():
    rng = np.random.default_rng(3)
    x0, x1, dt = _states(rng, 6)
    kind = DynamicsFactor(sigma=0.2)
    params = {"dt": dt}
    assert_kernel_matches_custom_factor(kind, (x0, x1), params)
    k0, k1 = gtsam.symbol("x", 0), gtsam.symbol("x", 1)
    for b in range(6):
        f = kind.custom_factor([k0, k1], dt=dt[b])
        assert isinstance(f.noiseModel(), gtsam.noiseModel.Gaussian)
        v = gtsam.Values()
        v.insert(k0, x0[b])
        v.insert(k1, x1[b])
        p0, v0, p1, v1 = x0[b, :2], x0[b, 2:], x1[b, :2], x1[b, 2:]
        e = np.concatenate([p0 + dt[b] * v0 - p1, v0 - v1])
        Lam = np.linalg.inv(_van_loan_covariance(dt[b], 0.2))
        assert f.error(v) == pytest.approx(0.5 * e @ Lam @ e, rel=1e-9)


def test_linear_flag_and_state_independent_jacobian():
    rng = np.random.default_rng(4)
    kind = DynamicsFactor()
    assert kind.linear
    dt = np.full(5, 0.5)
    a = kind.error(_states(rng, 5)[:2], {"dt": dt})[1]
    b = kind.error(_states(rng, 5)[:2], {"dt": dt})[1]
    for ja, jb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ja, jb)


def test_nonpositive_dt_rejected():
    kind = DynamicsFactor()
    with pytest.raises(ValueError, match="dt"):
        kind.information({"dt": np.array([0.5, 0.0])}, 2)
