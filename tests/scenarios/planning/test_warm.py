"""New robots' warm start (:class:`~gbp_gtsam.scenarios.planning.warm.WarmChains`): a kept
chain engine gives a new engine's numbers, byte for byte, and they are the chain's exact
posterior (a dense solve)."""

import numpy as np
import pytest

from gbp_gtsam.scenarios.planning.batched import TeamEngine
from gbp_gtsam.scenarios.planning.robots import step_dts
from gbp_gtsam.scenarios.planning.terms import horizon_model
from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig
from gbp_gtsam.solvers.engine import GBPEngine
from gbp_gtsam.solvers.graph import Variables


def team(damping: float) -> TeamEngine:
    cfg = PlannerConfig.gbpplanner_circle(horizon=4.0, damping=damping)
    t0, steps = cfg.timesteps()
    return TeamEngine(cfg, horizon_model(cfg), step_dts(t0, steps))


def case(rng: np.random.Generator, n: int, K: int) -> tuple[np.ndarray, np.ndarray]:
    """Start means ``(n K, 4)`` and anchor targets ``(2 n, 4)`` of ``n`` robots."""
    return rng.normal(0.0, 3.0, (n * K, 4)), rng.normal(0.0, 3.0, (2 * n, 4))


def new_engine_chain(t: TeamEngine, start: np.ndarray, targets: np.ndarray) -> tuple:
    """The warm start as a new engine on which every group updates (before WarmChains)."""
    n, K = targets.shape[0] // 2, t.K
    V = n * K
    chain = GBPEngine(
        Variables(np.arange(V, dtype=np.int64), np.full(V, 4), np.ones(V, bool), start),
        t._chain_groups(n, targets),
        t._options,
        rng=np.random.default_rng(0),
    )
    t._load_linear(chain, n)
    t._reset_anchors(chain)
    chain.refresh_beliefs(means=False)
    for _ in range(K - 1):
        chain.iterate(means=False)
    return chain.messages(1, 0), chain.messages(1, 1), chain.classes[0].mean.copy()


@pytest.mark.parametrize("damping", [0.0, 0.3])
def test_kept_chain_engine_gives_a_new_engines_numbers(damping):
    t = team(damping)
    rng = np.random.default_rng(4)
    for n in (1, 2, 1, 3, 2, 1):  # each size's engine made once, then reused
        start, targets = case(rng, n, t.K)
        got = t._chains.solve(start, targets)
        want = new_engine_chain(t, start, targets)
        for a, b in zip(got, want, strict=True):
            assert a.shape == b.shape
            assert np.array_equal(a, b)  # bit for bit
    assert sorted(t._chains._kept) == [1, 2, 3]


def test_restart_refuses_a_start_of_the_wrong_shape_and_keeps_the_engine():
    t = team(0.0)
    start, targets = case(np.random.default_rng(1), 2, t.K)
    t._chains.solve(start, targets)
    chain = t._chains._kept[2]
    before = chain.classes[0].msg.copy()
    for bad in (start.T, start[:-1], start[:, :3]):
        with pytest.raises(ValueError, match=r"restart: start has shape .* expected \("):
            chain.restart(bad)
    assert np.array_equal(chain.classes[0].msg, before)  # nothing reset


def test_warm_start_means_are_the_chains_posterior():
    """The means after ``K - 1`` iterations are the dense solve of the anchored chain: the
    dynamics potentials plus ``λ_p I`` at both ends (information ``λ_p`` times the
    targets)."""
    t = team(0.0)
    K = t.K
    rng = np.random.default_rng(9)
    start, targets = case(rng, 2, K)
    _, _, mean = t._chains.solve(start, targets)
    lam_dyn = t._dyn_block[0]  # (8, 8, K - 1)
    lam_p = 1.0 / t.cfg.planning.sigma_pose**2
    for r in range(2):
        L = np.zeros((4 * K, 4 * K))
        eta = np.zeros(4 * K)
        for k in range(K - 1):
            L[4 * k : 4 * k + 8, 4 * k : 4 * k + 8] += lam_dyn[:, :, k]
        for j, v in ((0, 0), (1, K - 1)):
            L[4 * v : 4 * v + 4, 4 * v : 4 * v + 4] += lam_p * np.eye(4)
            eta[4 * v : 4 * v + 4] += lam_p * targets[2 * r + j]
        dense = np.linalg.solve(L, eta).reshape(K, 4)
        got = mean[:, r * K : (r + 1) * K].T
        np.testing.assert_allclose(got, dense, rtol=1e-9, atol=1e-9 * np.abs(dense).max())
