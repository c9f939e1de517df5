"""The engine's belief and damping rules, each on a case built to show it."""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
import pytest

from gbp_gtsam.factors import FactorKind
from gbp_gtsam.solvers import EngineOptions, GBPEngine, analyse
from gbp_gtsam.solvers.graph import FactorGroup


@dataclass(frozen=True)
class Direction(FactorKind):
    """``e = uᵀx - z`` on a 4-d state: information along one direction ``u``."""

    sigma: float = 1.0
    name = "test-direction"
    dims = (4,)
    residual_dim = 1
    linear = True
    param_shapes = {"u": (4,), "z": ()}

    def error(self, xs, p):
        e = np.einsum("bi,bi->b", xs[0], p["u"]) - p["z"]
        return e[:, None], (p["u"][:, None, :],)

    def information(self, p, B):
        return np.full((B, 1, 1), 1.0 / self.sigma**2)


def _engine(directions, sigmas=None, rank_tolerance=None):
    kinds = [Direction(sigma=s) for s in (sigmas or [1.0] * len(directions))]
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    for kind, (u, z) in zip(kinds, directions, strict=True):
        g.add(kind.custom_factor([0], u=np.asarray(u, float), z=np.float64(z)))
    v.insert(0, np.zeros(4))
    variables, groups = analyse(g, v)
    opts = (
        EngineOptions() if rank_tolerance is None else EngineOptions(rank_tolerance=rank_tolerance)
    )
    return GBPEngine(variables, groups, opts)


def test_a_belief_without_full_rank_keeps_its_whole_mean():
    """Information on x and y only: the mean does not move at all (before: x and y moved,
    vx and vy were held), and the variable is reported deficient."""
    eng = _engine([([1, 0, 0, 0], 3.0), ([0, 1, 0, 0], -2.0)])
    eng.iterate()
    assert np.array_equal(eng.mean_of(0), np.zeros(4))
    assert eng.deficient_keys() == [0]
    eng4 = _engine(
        [([1, 0, 0, 0], 3.0), ([0, 1, 0, 0], -2.0), ([0, 0, 1, 0], 1), ([0, 0, 0, 1], 0)]
    )
    eng4.iterate()
    np.testing.assert_allclose(eng4.mean_of(0), [3.0, -2.0, 1.0, 0.0], atol=1e-12)
    assert eng4.deficient_keys() == []


def test_rounding_noise_is_not_information():
    """Three directions carry information; the fourth only a 1e-11 relative eigenvalue
    (what rounding leaves in sums of low-rank Schur messages), saying nonsense (50 m).
    The relative pivot test (1e-12 of the pivot's own diagonal) lets it through; the rank
    tolerance (1e-9 of the belief's largest diagonal) holds the belief. Treated as
    information (rank tolerance 0) the mean jumps to the nonsense."""
    rng = np.random.default_rng(0)
    basis = np.linalg.qr(rng.normal(size=(4, 4)))[0]
    dirs = [(basis[:, i], z) for i, z in zip(range(3), (1.0, -1.0, 2.0), strict=True)]
    noise = (basis[:, 3], 50.0)
    sig = [1.0, 1.0, 1.0, 1.0 / np.sqrt(1e-11)]
    held = _engine([*dirs, noise], sig)
    held.iterate()
    assert held.deficient_keys() == [0]
    assert np.array_equal(held.mean_of(0), np.zeros(4))
    solved = _engine([*dirs, noise], sig, rank_tolerance=0.0)
    solved.iterate()
    assert solved.deficient_keys() == []
    assert abs(basis[:, 3] @ solved.mean_of(0) - 50.0) < 1e-3  # the "noise" decides


@pytest.mark.parametrize("engine_damping, group_damping", [(0.0, 0.5), (0.5, 0.0), (0.3, None)])
def test_group_damping_overrides_the_engine_damping(engine_damping, group_damping):
    """One iteration from zero messages: a damped message is (1 - α) times the undamped."""
    kind = Direction()
    group = FactorGroup(
        "direction",
        (4,),
        np.array([[0]]),
        kind=kind,
        params={"u": np.array([[1.0, 0, 0, 0]]), "z": np.array([2.0])},
        damping=group_damping,
    )
    from gbp_gtsam.solvers.graph import Variables

    var = Variables(np.array([0]), np.array([4]), np.array([True]), [np.zeros(4)])
    undamped = GBPEngine(
        var, [FactorGroup("d", (4,), np.array([[0]]), kind=kind, params=dict(group.params))]
    )
    damped = GBPEngine(var, [group], EngineOptions(damping=engine_damping))
    undamped.iterate()
    damped.iterate()
    alpha = engine_damping if group_damping is None else group_damping
    np.testing.assert_allclose(damped.classes[0].msg, (1 - alpha) * undamped.classes[0].msg)


def test_group_damping_is_validated():
    with pytest.raises(ValueError, match="damping=1.0"):
        FactorGroup("d", (4,), np.array([[0]]), kind=Direction(), params={}, damping=1.0)
