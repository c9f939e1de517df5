import gtsam
import numpy as np
import pytest

from gbp_gtsam.factors import DynamicsFactor, PoseFactor
from gbp_gtsam.testing import (
    assert_jacobians_match,
    assert_kernel_matches_custom_factor,
    assert_kernel_shapes,
    gtsam_information_form,
)

BATCHES = (1, 7, 1000)  # one instance, a few, a planner-sized batch


@pytest.mark.parametrize("batch", BATCHES)
def test_shapes(batch):
    rng = np.random.default_rng(batch)
    kind = PoseFactor()
    x = rng.normal(size=(batch, 4))
    assert_kernel_shapes(kind, (x,), {"target": rng.normal(size=(batch, 4))})


def test_error_and_jacobian_against_finite_differences():
    rng = np.random.default_rng(0)
    kind = PoseFactor(sigma=0.3)
    x, t = rng.normal(size=(20, 4)), rng.normal(size=(20, 4))
    e, (j,) = kind.error((x,), {"target": t})
    np.testing.assert_allclose(e, x - t)
    assert_jacobians_match(kind, (x,), {"target": t}, rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize("sigma", [1e-15, 0.3])
def test_custom_factor_and_prior_factor_vector_match_kernel(sigma):
    rng = np.random.default_rng(1)
    kind = PoseFactor(sigma=sigma)
    x, t = rng.normal(size=(5, 4)), rng.normal(size=(5, 4))
    params = {"target": t}
    assert_kernel_matches_custom_factor(kind, (x,), params)
    lin = kind.linearize((x,), params)
    key = gtsam.symbol("x", 0)
    for b in range(5):
        prior = gtsam.PriorFactorVector(key, t[b], gtsam.noiseModel.Isotropic.Sigma(4, sigma))
        values = gtsam.Values()
        values.insert(key, x[b])
        lam, eta = gtsam_information_form(prior, values, x[b])
        np.testing.assert_allclose(lam, lin.lam[b], rtol=1e-12)
        np.testing.assert_allclose(eta, lin.eta[b], rtol=1e-9, atol=1e-9 * np.abs(eta).max())
        np.testing.assert_allclose(lin.eta[b], t[b] / sigma**2, rtol=1e-12)


def test_default_sigma_is_the_papers_and_noise_model_stays_finite():
    kind = PoseFactor()
    assert kind.sigma == 1e-15
    f = kind.custom_factor([gtsam.symbol("x", 0)], target=np.zeros(4))
    assert not isinstance(f.noiseModel(), gtsam.noiseModel.Constrained)
    np.testing.assert_allclose(
        kind.information({"target": np.zeros((1, 4))}, 1)[0], 1e30 * np.eye(4)
    )


def test_anchored_chain_solved_by_lm_keeps_anchors_and_no_nan():
    rng = np.random.default_rng(2)
    n, dt = 6, 0.5
    start = np.array([0.0, 0.0, 1.0, 0.5])
    goal = np.array([4.0, -1.0, 0.0, 0.0])
    pose, dyn = PoseFactor(), DynamicsFactor(sigma=0.1)
    keys = [gtsam.symbol("x", i) for i in range(n)]
    graph = gtsam.NonlinearFactorGraph()
    graph.add(pose.custom_factor([keys[0]], target=start))
    graph.add(pose.custom_factor([keys[-1]], target=goal))
    for i in range(n - 1):
        graph.add(dyn.custom_factor([keys[i], keys[i + 1]], dt=dt))
    init = gtsam.Values()
    for i, k in enumerate(keys):
        init.insert(k, start + (goal - start) * i / (n - 1) + rng.normal(scale=0.5, size=4))
    result = gtsam.LevenbergMarquardtOptimizer(
        graph, init, gtsam.LevenbergMarquardtParams()
    ).optimize()
    xs = np.array([result.atVector(k) for k in keys])
    assert np.all(np.isfinite(xs))
    np.testing.assert_allclose(xs[0], start, atol=1e-9)
    np.testing.assert_allclose(xs[-1], goal, atol=1e-9)
    # The middle must be the optimum of the dynamics chain with both ends fixed: compare
    # with a dense solve of the (well conditioned) reduced problem.
    lin = dyn.linearize((xs[:-1], xs[1:]), {"dt": np.full(n - 1, dt)})
    H = np.zeros((4 * n, 4 * n))
    g = np.zeros(4 * n)
    for i in range(n - 1):
        s = slice(4 * i, 4 * i + 8)
        H[s, s] += lin.lam[i]
        g[s] += lin.eta[i]
    free = slice(4, 4 * (n - 1))
    fixed = np.r_[0:4, 4 * (n - 1) : 4 * n]
    rhs = g[free] - H[free][:, fixed] @ np.concatenate([start, goal])
    mid = np.linalg.solve(H[free, free], rhs)
    np.testing.assert_allclose(xs[1:-1].ravel(), mid, atol=1e-6)


def test_bad_sigma_rejected():
    with pytest.raises(ValueError, match="sigma"):
        PoseFactor(sigma=0.0)
