"""Bad input to the solvers: each gets a clear error or an honest result naming the problem."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from gbp_gtsam.factors import PoseFactor
from gbp_gtsam.factors.kind import FactorShapeError
from gbp_gtsam.solvers import GBPConfig, LMConfig, solve_gbp, solve_lm
from gbp_gtsam.solvers.jacobian_check import JacobianMismatchWarning, check_jacobians

UNIT2 = gtsam.noiseModel.Isotropic.Sigma(2, 1.0)


def test_a_kind_on_a_value_of_the_wrong_dimension_is_named():
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    g.add(PoseFactor(sigma=1.0).custom_factor([1], target=np.zeros(4)))
    v.insert(1, np.zeros(2))
    with pytest.raises(ValueError, match=r"factor 0 \(pose\) expects a 4-d value .* 2-d"):
        solve_gbp(g, v)
    with pytest.raises(FactorShapeError, match="pose factor: key 1 holds a 2-d value"):
        solve_lm(g, v)


def _wrong_sign(this, values, H):
    x = values.atVector(this.keys()[0])
    if H is not None:
        H[0] = -np.eye(2)
    return x - np.array([1.0, 2.0])


def test_a_wrong_sign_jacobian_is_named_by_both_solvers():
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    g.add(gtsam.CustomFactor(UNIT2, [1], _wrong_sign))
    v.insert(1, np.zeros(2))
    with pytest.warns(JacobianMismatchWarning, match="factor 0"):
        r = solve_gbp(g, v)
    assert not r.converged and "diverging" in r.reason and "factor(s) 0" in r.reason
    with pytest.warns(JacobianMismatchWarning):
        lm = solve_lm(g, v)
    assert not lm.converged and "Jacobian" in lm.reason and "factor(s) 0" in lm.reason


def test_the_jacobian_check_passes_right_factors_and_skips_builtins():
    def right(this, values, H):
        x = values.atVector(this.keys()[0])
        if H is not None:
            H[0] = np.diag([2 * x[0], 1.0])
        return np.array([x[0] ** 2, x[1]]) - 1.0

    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    g.add(gtsam.CustomFactor(UNIT2, [1], right))
    g.add(gtsam.PriorFactorVector(1, np.ones(2), UNIT2))
    g.add(gtsam.CustomFactor(UNIT2, [1], _wrong_sign))
    v.insert(1, np.array([0.7, -0.3]))
    with pytest.warns(JacobianMismatchWarning):
        found = check_jacobians(g, v)
    assert [m.index for m in found] == [2]


def test_a_key_missing_from_initial_is_the_one_named():
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    g.add(gtsam.PriorFactorVector(1, np.zeros(2), UNIT2))
    g.add(gtsam.BetweenFactorVector(1, gtsam.symbol("x", 7), np.zeros(2), UNIT2))
    v.insert(1, np.zeros(2))
    with pytest.raises(ValueError, match="x7 has no initial value"):
        solve_gbp(g, v)
    with pytest.raises(ValueError, match="missing graph key.*x7"):
        solve_lm(g, v)


def test_empty_graphs_are_refused():
    for solve in (solve_gbp, solve_lm):
        with pytest.raises(ValueError, match="no factors"):
            solve(gtsam.NonlinearFactorGraph(), gtsam.Values())


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"max_iterations": 0}, "max_iterations"),
        ({"max_iterations": 2.5}, "max_iterations"),
        ({"tolerance": -1.0}, "tolerance"),
        ({"tolerance": float("nan")}, "tolerance"),
        ({"damping": 1.0}, "damping"),
        ({"dropout": -0.1}, "dropout"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"relinearize": "sometimes"}, "relinearize"),
        ({"relinearize_threshold": -1.0}, "relinearize_threshold"),
        ({"track_error": "yes"}, "track_error"),
        ({"pivot_tolerance": 2.0}, "pivot_tolerance"),
        ({"rank_tolerance": -1.0}, "rank_tolerance"),
        ({"schedule": []}, "empty"),
    ],
)
def test_gbp_settings_are_validated(kw, match):
    with pytest.raises(ValueError, match=match):
        GBPConfig(**kw)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"max_iterations": 0}, "max_iterations"),
        ({"relative_tolerance": -1.0}, "relative_tolerance"),
        ({"absolute_tolerance": float("inf")}, "absolute_tolerance"),
        ({"lambda_initial": 0.0}, "lambda_initial"),
        ({"lambda_factor": 1.0}, "lambda_factor"),
        ({"method": "nope"}, "method"),
    ],
)
def test_lm_settings_are_validated(kw, match):
    with pytest.raises(ValueError, match=match):
        LMConfig(**kw)


def test_a_weak_but_well_posed_prior_is_accepted_by_both():
    """σ = 1e15 (information 1e-30): tiny, but the system is not singular."""
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    g.add(gtsam.PriorFactorVector(1, np.ones(2), gtsam.noiseModel.Isotropic.Sigma(2, 1e15)))
    v.insert(1, np.zeros(2))
    lm = solve_lm(g, v)
    assert lm.converged
    np.testing.assert_allclose(lm.values.atVector(1), [1.0, 1.0], atol=1e-9)
    gbp = solve_gbp(g, v)
    assert gbp.converged
    np.testing.assert_allclose(gbp.values.atVector(1), [1.0, 1.0], atol=1e-9)
