"""Translated GTSAM built-ins equal the GTSAM factors: error and linearize (A, b)."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from gbp_gtsam import lie
from gbp_gtsam.factors.builtin import (
    BetweenKind,
    PriorKind,
    potentials_from_whitened,
    robust_of,
    translate,
)
from gbp_gtsam.factors.kind import read_slot
from gbp_gtsam.solvers import analyse
from gbp_gtsam.testing import assert_jacobians_match

DIM = {"Vector": 4, "Point2": 2, "Point3": 3, "Rot2": 1, "Pose2": 3, "Rot3": 3, "Pose3": 6}


def _value(space: str, rng, near_pi: bool = False):
    """A random GTSAM value; ``near_pi``: its rotation angle within 1e-6 of ±π."""
    if space == "Vector":
        return rng.normal(size=4)
    if space in ("Point2", "Point3"):
        return rng.normal(size=DIM[space]) * 3.0
    G = lie.GROUPS[space]
    if space == "Rot2":
        th = np.pi - 1e-6 * rng.random() if near_pi else rng.uniform(-np.pi, np.pi)
        return gtsam.Rot2(float(th * rng.choice([-1.0, 1.0])))
    v = rng.normal(size=(1, G.dim)) * 1.5
    if near_pi:
        if space == "Pose2":
            v[0, 2] = rng.choice([-1.0, 1.0]) * (np.pi - 1e-6 * rng.random())
        else:
            w = v[0, :3] / np.linalg.norm(v[0, :3])
            v[0, :3] = (np.pi - 1e-6 * rng.random()) * w
    return G.to_gtsam(G.expmap(v)[0])


def _noise(m: int, rng, kind: str):
    if kind == "unit":
        return gtsam.noiseModel.Unit.Create(m)
    if kind == "diagonal":
        return gtsam.noiseModel.Diagonal.Sigmas(rng.uniform(0.05, 0.5, m))
    L = rng.normal(size=(m, m))
    return gtsam.noiseModel.Gaussian.Covariance(L @ L.T + m * np.eye(m))


def _compare(factor, values, keys, rtol=1e-9):
    """The translated kind's error, Λ and η (plain and batch-last) against GTSAM's."""
    found = translate(factor)
    assert found is not None, type(factor).__name__
    kind, params = found
    slots = zip(keys, kind.spaces, kind.dims, strict=True)
    xs = [read_slot(values, k, sp, d) for k, sp, d in slots]
    P = {k: np.asarray(v)[None] for k, v in params.items()}
    lin = kind.linearize(xs, P)
    A, b = factor.linearize(values).jacobian()
    x0 = kind.chart_point(xs)[0]
    lam, eta = A.T @ A, A.T @ (A @ x0 + b)
    scale_l, scale_e = max(1.0, np.abs(lam).max()), max(1.0, np.abs(eta).max())
    np.testing.assert_allclose(lin.error[0], factor.error(values), rtol=rtol, atol=1e-12)
    np.testing.assert_allclose(kind.errors(xs, P)[0], factor.error(values), rtol=rtol, atol=1e-12)
    np.testing.assert_allclose(lin.lam[0], lam, atol=rtol * scale_l)
    np.testing.assert_allclose(lin.eta[0], eta, atol=rtol * scale_e)
    e, _ = kind.error(xs, P)
    np.testing.assert_allclose(
        kind.residual(xs, P), e, atol=1e-14
    )  # the residual alone is the same
    fast = getattr(kind, "linearize_batch_last", None)
    if fast is not None:
        eta_t, lam_t, err_t = fast(xs, P, x0[:, None])
        np.testing.assert_allclose(lam_t[:, :, 0], lam, atol=rtol * scale_l)
        np.testing.assert_allclose(eta_t[:, 0], eta, atol=rtol * scale_e)
        np.testing.assert_allclose(err_t[0], factor.error(values), rtol=rtol, atol=1e-12)
    return kind


SPACES = list(DIM)


CASES = [(s, False) for s in SPACES] + [(s, True) for s in ("Rot2", "Pose2", "Rot3", "Pose3")]


@pytest.mark.parametrize("space,near_pi", CASES, ids=[f"{s}{'-near-pi' * p}" for s, p in CASES])
@pytest.mark.parametrize("noise", ["unit", "diagonal", "full"])
def test_prior_and_between_equal_gtsam(space, noise, near_pi):
    """Random points; ``near_pi``: every value's rotation within 1e-6 of ±π (both sides)."""
    rng = np.random.default_rng(SPACES.index(space) * 10 + 2 * near_pi + len(noise))
    m = DIM[space]
    for _ in range(8):
        v = gtsam.Values()
        v.insert(1, _value(space, rng, near_pi))
        v.insert(2, _value(space, rng, near_pi))
        # the measurement is generic: a residual angle in (1e-5, 1e-3) would hit the band
        # where GTSAM's own Pose2 LogmapDerivative loses digits (see test_lie.py)
        z = _value(space, rng)
        prior = getattr(gtsam, "PriorFactor" + space)(1, z, _noise(m, rng, noise))
        kind = _compare(prior, v, [1])
        assert isinstance(kind, PriorKind)
        between = getattr(gtsam, "BetweenFactor" + space)(1, 2, z, _noise(m, rng, noise))
        kind = _compare(between, v, [1, 2])
        assert isinstance(kind, BetweenKind)
        assert kind.linear == (space in ("Vector", "Point2", "Point3"))


def test_pose2_between_across_the_angle_wrap():
    """Measured and relative angles on both sides of ±π: the residual's angle wraps."""
    rng = np.random.default_rng(7)
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.1, 0.2, 0.05]))
    for t1, t2, tz in [(3.1, -3.1, 0.05), (-3.1, 3.1, -0.05), (0.0, 3.14159, -3.0)]:
        v = gtsam.Values()
        v.insert(1, gtsam.Pose2(rng.normal(), rng.normal(), t1))
        v.insert(2, gtsam.Pose2(rng.normal(), rng.normal(), t2))
        f = gtsam.BetweenFactorPose2(1, 2, gtsam.Pose2(0.3, -0.2, tz), noise)
        _compare(f, v, [1, 2])


@pytest.mark.parametrize("space", ["Rot3", "Pose3"])
def test_residual_rotation_near_pi_equals_gtsam(space):
    """``e = Log(x)`` with the rotation angle of ``x`` at π - 1e-3 … π - 1e-7 (GTSAM's
    own LogmapDerivative there is good to ~5e-8: compared at 1e-6)."""
    rng = np.random.default_rng(9)
    G = lie.GROUPS[space]
    noise = gtsam.noiseModel.Diagonal.Sigmas(rng.uniform(0.1, 0.5, G.dim))
    for gap in (1e-3, 1e-5, 1e-7):
        axis = rng.normal(size=3)
        xi = np.zeros(G.dim)
        xi[:3] = (np.pi - gap) * axis / np.linalg.norm(axis)
        if space == "Pose3":
            xi[3:] = rng.normal(size=3)
        v = gtsam.Values()
        v.insert(1, G.to_gtsam(G.expmap(xi[None])[0]))
        f = getattr(gtsam, "PriorFactor" + space)(1, G.to_gtsam(G.identity(1)[0]), noise)
        _compare(f, v, [1], rtol=1e-6)


ROBUST = [
    ("Huber", gtsam.noiseModel.mEstimator.Huber.Create(1.3)),
    ("Cauchy", gtsam.noiseModel.mEstimator.Cauchy.Create(0.7)),
    ("Tukey", gtsam.noiseModel.mEstimator.Tukey.Create(4.685)),
]


@pytest.mark.parametrize("name,est", ROBUST, ids=[r[0] for r in ROBUST])
def test_robust_models_translated_exactly(name, est):
    rng = np.random.default_rng(3)
    base = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.3, 0.2, 0.1]))
    noise = gtsam.noiseModel.Robust.Create(est, base)
    (loss, k), _ = robust_of(noise)
    assert loss == name.lower()
    for _ in range(10):  # residuals from well inside to far beyond k
        v = gtsam.Values()
        v.insert(1, _value("Pose2", rng))
        v.insert(2, _value("Pose2", rng))
        f = gtsam.BetweenFactorPose2(1, 2, _value("Pose2", rng), noise)
        kind = _compare(f, v, [1, 2])
        assert kind.robust == (loss, k)


def test_other_robust_models_keep_the_per_factor_path():
    base = gtsam.noiseModel.Unit.Create(3)
    scalar = gtsam.noiseModel.mEstimator.Huber.Create(
        1.0, gtsam.noiseModel.mEstimator.Base.ReweightScheme.Scalar
    )
    for est in (gtsam.noiseModel.mEstimator.GemanMcClure.Create(1.0), scalar):
        f = gtsam.BetweenFactorPose2(1, 2, gtsam.Pose2(), gtsam.noiseModel.Robust.Create(est, base))
        assert translate(f) is None


RANGE_BEARING = [
    ("RangeFactor2", "Point2", "Point2"),
    ("RangeFactor3", "Point3", "Point3"),
    ("RangeFactor2D", "Pose2", "Point2"),
    ("RangeFactor3D", "Pose3", "Point3"),
    ("RangeFactorPose2", "Pose2", "Pose2"),
    ("RangeFactorPose3", "Pose3", "Pose3"),
    ("BearingFactor2D", "Pose2", "Point2"),
    ("BearingFactorPose2", "Pose2", "Pose2"),
    ("BearingRangeFactor2D", "Pose2", "Point2"),
    ("BearingRangeFactorPose2", "Pose2", "Pose2"),
]


@pytest.mark.parametrize("name,s1,s2", RANGE_BEARING, ids=[r[0] for r in RANGE_BEARING])
def test_range_and_bearing_equal_gtsam(name, s1, s2):
    rng = np.random.default_rng(11)
    for _ in range(10):
        v = gtsam.Values()
        v.insert(1, _value(s1, rng))
        v.insert(2, _value(s2, rng))
        if name.startswith("Range"):
            f = getattr(gtsam, name)(1, 2, rng.uniform(1, 3), _noise(1, rng, "diagonal"))
        elif name.startswith("BearingRange"):
            z = gtsam.Rot2(rng.uniform(-3, 3))
            f = getattr(gtsam, name)(1, 2, z, rng.uniform(1, 3), _noise(2, rng, "full"))
        else:
            f = getattr(gtsam, name)(1, 2, gtsam.Rot2(rng.uniform(-3, 3)), _noise(1, rng, "unit"))
        _compare(f, v, [1, 2])


@pytest.mark.parametrize("space", ["Pose2", "Rot3", "Pose3"])
def test_translated_jacobians_equal_central_differences(space):
    rng = np.random.default_rng(5)
    G = lie.GROUPS[space]
    x1, x2, z = (G.expmap(rng.normal(size=(6, G.dim))) for _ in range(3))
    R = np.broadcast_to(np.eye(G.dim), (6, G.dim, G.dim))
    assert_jacobians_match(BetweenKind(space, G.dim), (x1, x2), {"z": z, "R": R})
    assert_jacobians_match(PriorKind(space, G.dim), (x1,), {"z": z, "R": R})


def test_potentials_from_whitened_is_a_t_a():
    rng = np.random.default_rng(0)
    A, b, x0 = rng.normal(size=(3, 5, 7)), rng.normal(size=(3, 7)), rng.normal(size=(5, 7))
    eta, lam, err = potentials_from_whitened(A, b, x0, None)
    for i in range(7):
        Ai = A[:, :, i]
        np.testing.assert_allclose(lam[:, :, i], Ai.T @ Ai, atol=1e-12)
        np.testing.assert_allclose(eta[:, i], Ai.T @ (Ai @ x0[:, i] + b[:, i]), atol=1e-12)
        np.testing.assert_allclose(err[i], 0.5 * b[:, i] @ b[:, i])


def test_analyse_translates_and_keeps_unknown_types():
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    n3 = gtsam.noiseModel.Isotropic.Sigma(3, 0.1)
    g.add(gtsam.PriorFactorPose2(0, gtsam.Pose2(), n3))
    g.add(gtsam.BetweenFactorPose2(0, 1, gtsam.Pose2(1, 0, 0.1), n3))
    g.add(gtsam.BetweenFactorPose2(1, 2, gtsam.Pose2(1, 0, 0.1), n3))
    g.add(gtsam.PriorFactorUnit3(3, gtsam.Unit3(), gtsam.noiseModel.Isotropic.Sigma(2, 0.1)))
    for k in range(3):
        v.insert(k, gtsam.Pose2(k, 0.1, 0.0))
    v.insert(3, gtsam.Unit3(np.array([0.0, 1.0, 0.0])))
    _, groups = analyse(g, v)
    labels = sorted(x.label for x in groups)
    assert labels == ["BetweenFactorPose2", "PriorFactorPose2", "PriorFactorUnit3(2,)"]
    kinds = [x for x in groups if x.kind is not None]
    assert all(x.kind.spaces[0] == "Pose2" for x in kinds)
    _, groups = analyse(g, v, translate=False)
    assert all(x.kind is None for x in groups)
