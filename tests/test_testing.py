"""gbp_gtsam.testing catches what it is meant to catch."""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace
from pathlib import Path

import gtsam
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "solvers"))
from gbp_graphs import RangeKind, range_graph, vector_chain  # noqa: E402

from gbp_gtsam.factors import Linearization  # noqa: E402
from gbp_gtsam.solvers import GBPConfig, solve_lm  # noqa: E402
from gbp_gtsam.testing import (  # noqa: E402
    assert_gbp_matches_lm,
    assert_jacobians_match,
    assert_kernel_matches_custom_factor,
    assert_kernel_shapes,
    gtsam_information_form,
)


@dataclass(frozen=True)
class _BadJacobian(RangeKind):
    name = "bad-jacobian"

    def error(self, xs, p):
        e, (j0, j1) = super().error(xs, p)
        return e, (j0, 1.1 * j1)  # 10 % off


def _points(rng, B=5):
    return (rng.normal(size=(B, 2)), rng.normal(size=(B, 2)) + 3.0)


def test_jacobian_check_passes_on_a_correct_kind_and_fails_on_a_wrong_one():
    rng = np.random.default_rng(0)
    xs = _points(rng)
    params = {"r": np.full(5, 2.0)}
    assert_jacobians_match(RangeKind(), xs, params)
    with pytest.raises(AssertionError, match="bad-jacobian: Jacobian 1"):
        assert_jacobians_match(_BadJacobian(), xs, params)


def test_kernel_matches_custom_factor():
    rng = np.random.default_rng(1)
    assert_kernel_matches_custom_factor(RangeKind(), _points(rng), {"r": np.full(5, 2.0)})


def test_gbp_matches_lm_on_a_tree_with_covariances():
    g, v = vector_chain(7, tree=True)
    res, ref = assert_gbp_matches_lm(g, v, covariance_rtol=1e-8)
    assert res.solver == "gbp" and ref.solver == "lm"


def test_gbp_matches_lm_fails_when_gbp_stops_early():
    g, v = range_graph()
    with pytest.raises(AssertionError, match="differs from LM"):
        assert_gbp_matches_lm(g, v, GBPConfig(max_iterations=2))


def test_gbp_matches_lm_fails_on_a_non_finite_mean():
    g, v = vector_chain(4)
    ref = solve_lm(g, v)
    bad = gtsam.Values(ref.values)
    key = bad.keys()[2]
    bad.update(key, np.array([np.nan, 0.0]))
    name = gtsam.DefaultKeyFormatter(key)
    with pytest.raises(AssertionError, match=f"GBP mean of {name} differs from LM by nan"):
        assert_gbp_matches_lm(g, v, reference=replace(ref, values=bad))


def test_gbp_matches_lm_covariance_check_fails_on_a_loop():
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    nm = gtsam.noiseModel.Isotropic.Sigma(2, 0.5)
    g.add(gtsam.PriorFactorVector(0, np.zeros(2), nm))
    for a, b in ((0, 1), (1, 2), (2, 0)):
        g.add(gtsam.BetweenFactorVector(a, b, np.zeros(2), nm))
    for k in range(3):
        v.insert(k, np.ones(2) * k)
    assert_gbp_matches_lm(g, v)  # means are exact on the loop
    with pytest.raises(AssertionError, match="marginal covariance"):
        assert_gbp_matches_lm(g, v, covariance_rtol=1e-6)  # variances are not


def test_errors_equal_the_linearization_and_the_custom_factor():
    @dataclass(frozen=True)
    class _Huber(RangeKind):
        robust: tuple = ("huber", 1.0)

    rng = np.random.default_rng(3)
    xs = _points(rng, B=6)
    params = {"r": rng.uniform(0.5, 6.0, 6)}
    for kind in (RangeKind(), _Huber()):
        errs = kind.errors(xs, params)
        np.testing.assert_allclose(errs, kind.linearize(xs, params).error, rtol=1e-12)
        values = gtsam.Values()
        values.insert(1, xs[0][0])
        values.insert(2, xs[1][0])
        factor = kind.custom_factor([1, 2], r=params["r"][0])
        assert errs[0] == pytest.approx(factor.error(values), rel=1e-12)


@dataclass(frozen=True)
class _SkipsFar(RangeKind):
    """Skips pairs farther apart than 4 m although its Jacobian is not zero there."""

    name = "skips-far"

    def skip(self, xs, p):
        return np.linalg.norm(xs[1] - xs[0], axis=1) > 4.0


@dataclass(frozen=True)
class _WrongKernel(RangeKind):
    """Its batched kernel doubles the information of instance 2 only."""

    name = "wrong-kernel"

    def linearize(self, xs, params, x0=None):
        lin = super().linearize(xs, params, x0)
        lam = lin.lam.copy()
        lam[2] *= 2.0
        return Linearization(lin.eta, lam, lin.active, lin.error, lin.row)


def test_kernel_check_compares_the_chosen_instances_only():
    rng = np.random.default_rng(4)
    xs, params = _points(rng), {"r": np.full(5, 2.0)}
    assert_kernel_matches_custom_factor(_WrongKernel(), xs, params, instances=[0, 1, 3, 4])
    with pytest.raises(AssertionError, match="wrong-kernel instance 2: information"):
        assert_kernel_matches_custom_factor(_WrongKernel(), xs, params, instances=[2])


def test_kernel_check_on_skipped_instances_only_when_asked():
    xs = (np.zeros((2, 2)), np.array([[1.0, 1.0], [5.0, 0.0]]))  # instance 1 is skipped
    params = {"r": np.full(2, 2.0)}
    assert not _SkipsFar().linearize(xs, params).active[1]
    assert_kernel_matches_custom_factor(_SkipsFar(), xs, params)
    with pytest.raises(AssertionError, match="skips-far instance 1: information"):
        assert_kernel_matches_custom_factor(_SkipsFar(), xs, params, skipped_are_zero=True)


def test_information_form_of_a_prior_is_the_closed_form():
    key, sigma = gtsam.symbol("x", 0), 0.4
    z, x = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.1, -0.7])
    prior = gtsam.PriorFactorVector(key, z, gtsam.noiseModel.Isotropic.Sigma(3, sigma))
    values = gtsam.Values()
    values.insert(key, x)
    lam, eta = gtsam_information_form(prior, values, x)
    np.testing.assert_allclose(lam, np.eye(3) / sigma**2, rtol=1e-12)
    np.testing.assert_allclose(eta, z / sigma**2, rtol=1e-12)  # eta = Λ z in absolute coords
    with pytest.raises(ValueError, match="3 tangent coordinates"):
        gtsam_information_form(prior, values, x[:2])


def test_shape_check_passes_on_a_correct_kind_and_names_a_wrong_output():
    @dataclass(frozen=True)
    class _NoRow(RangeKind):
        name = "no-row"

        def linearize(self, xs, params, x0=None):
            lin = super().linearize(xs, params, x0)
            return Linearization(lin.eta, lin.lam, lin.active, lin.error, None)

    @dataclass(frozen=True)
    class _NanEta(RangeKind):
        name = "nan-eta"

        def linearize(self, xs, params, x0=None):
            lin = super().linearize(xs, params, x0)
            return Linearization(lin.eta * np.nan, lin.lam, lin.active, lin.error, lin.row)

    rng = np.random.default_rng(5)
    xs, params = _points(rng), {"r": np.full(5, 2.0)}
    assert_kernel_shapes(RangeKind(), xs, params)
    with pytest.raises(AssertionError, match=r"no-row: linearize\(\).row has shape None"):
        assert_kernel_shapes(_NoRow(), xs, params)
    with pytest.raises(AssertionError, match=r"nan-eta: linearize\(\).eta is not finite"):
        assert_kernel_shapes(_NanEta(), xs, params)
