"""Batched Lie groups equal GTSAM's own operations, including near 0 and near π."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from gbp_gtsam import lie

GROUPS = list(lie.GROUPS.values())


def _random(group: lie.LieGroup, rng, n: int, scale: float) -> np.ndarray:
    if group is lie.Rot2:
        return lie.wrap(rng.uniform(-np.pi, np.pi, n))
    return group.expmap(rng.normal(size=(n, group.dim)) * scale)


def _near_pi(group: lie.LieGroup, rng, n: int, gap: float) -> np.ndarray:
    """Elements whose rotation angle is ``π - gap`` (either sign for 2-D)."""
    if group in (lie.Rot2, lie.Pose2):
        th = np.where(rng.random(n) < 0.5, 1.0, -1.0) * (np.pi - gap)
        if group is lie.Rot2:
            return th
        return np.stack([rng.normal(size=n), rng.normal(size=n), th], axis=1)
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    w = (np.pi - gap) * axis
    if group is lie.Rot3:
        return lie.Rot3.expmap(w)
    return lie.Pose3.expmap(np.concatenate([w, rng.normal(size=(n, 3))], axis=1))


def _close(a, b, tol):
    np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), atol=tol)


@pytest.mark.parametrize("group", GROUPS, ids=lambda g: g.name)
@pytest.mark.parametrize("scale", [1e-7, 0.7, 2.5])
def test_group_operations_equal_gtsam(group, scale):
    rng = np.random.default_rng(0)
    n = 25
    a, b = _random(group, rng, n, scale), _random(group, rng, n, scale)
    v = rng.normal(size=(n, group.dim)) * scale
    T = type(group.to_gtsam(a[0]))
    for i in range(n):
        A, B = group.to_gtsam(a[i]), group.to_gtsam(b[i])
        one = lambda x, i=i: x[i : i + 1]  # noqa: E731
        _close(group.compose(one(a), one(b))[0], group.from_gtsam(A.compose(B)), 1e-12)
        _close(group.between(one(a), one(b))[0], group.from_gtsam(A.between(B)), 1e-12)
        _close(group.inverse(one(a))[0], group.from_gtsam(A.inverse()), 1e-12)
        _close(group.expmap(one(v))[0], group.from_gtsam(T.Expmap(v[i])), 1e-12)
        _close(group.logmap(one(a))[0], T.Logmap(A), 1e-12)
        _close(group.retract(one(a), one(v))[0], group.from_gtsam(A.retract(v[i])), 1e-12)
        _close(group.local(one(a), one(b))[0], A.localCoordinates(B), 1e-11)
        _close(group.adjoint(one(a))[0], np.reshape(A.AdjointMap(), (group.dim,) * 2), 1e-12)


@pytest.mark.parametrize("group", GROUPS, ids=lambda g: g.name)
@pytest.mark.parametrize("gap", [1e-3, 1e-7])
def test_logmap_near_pi_equals_gtsam(group, gap):
    """Equal to GTSAM's to 1e-7 (GTSAM's Pose3 Logmap loses ~5e-8 in the translation at
    π - 1e-3), and exact: ``Exp(Log(x)) = x`` to rounding."""
    rng = np.random.default_rng(1)
    x = _near_pi(group, rng, 20, gap)
    T = type(group.to_gtsam(x[0]))
    for i in range(x.shape[0]):
        _close(group.logmap(x[i : i + 1])[0], T.Logmap(group.to_gtsam(x[i])), 1e-7)
    back = group.expmap(group.logmap(x))
    if group in (lie.Rot2, lie.Pose2):
        back, x = np.atleast_2d(back.T).T, np.atleast_2d(x.T).T
        _close(np.cos(back[..., -1]), np.cos(x[..., -1]), 1e-12)
        _close(np.sin(back[..., -1]), np.sin(x[..., -1]), 1e-12)
        _close(back[..., :-1], x[..., :-1], 1e-12)
    else:
        _close(back, x, 1e-12)


def _numeric_dlog(group, v, h=1e-6):
    """``∂ Log(Exp(v) Exp(δ)) / ∂δ`` by central differences ``(n, d, d)``."""
    n, d = v.shape
    out = np.zeros((n, d, d))
    x = group.expmap(v)
    for j in range(d):
        dp = np.zeros((n, d))
        dp[:, j] = h
        out[:, :, j] = (
            group.logmap(group.retract(x, dp)) - group.logmap(group.retract(x, -dp))
        ) / (2 * h)
    return out


@pytest.mark.parametrize("group", [lie.Pose2, lie.Rot3, lie.Pose3], ids=lambda g: g.name)
@pytest.mark.parametrize("scale", [1e-6, 3e-5, 1e-3, 0.8, 2.0])
def test_dlog_equals_finite_differences(group, scale):
    """Including 1e-5 < |θ| < 1e-3, where GTSAM's Pose2 LogmapDerivative loses digits."""
    rng = np.random.default_rng(2)
    v = rng.normal(size=(30, group.dim)) * scale
    if group is not lie.Pose2:  # keep the rotation angle below π
        v[:, :3] *= np.minimum(1.0, 3.0 / np.linalg.norm(v[:, :3], axis=1))[:, None]
    else:
        v[:, 2] = np.clip(v[:, 2], -3.0, 3.0)
    np.testing.assert_allclose(group.dlog(v), _numeric_dlog(group, v), atol=1e-7)


@pytest.mark.parametrize("group", [lie.Rot3, lie.Pose3], ids=lambda g: g.name)
def test_dlog_equals_gtsam_logmap_derivative(group):
    rng = np.random.default_rng(3)
    v = rng.normal(size=(20, group.dim))
    T = type(group.to_gtsam(group.identity(1)[0]))
    for i in range(v.shape[0]):
        _close(group.dlog(v[i : i + 1])[0], T.LogmapDerivative(v[i]), 1e-9)


def test_wrap_matches_rot2_theta_and_keeps_pi():
    th = np.array([np.pi, -np.pi, 3 * np.pi, 0.5, -7.0, 1e-17])
    want = [gtsam.Rot2(float(t)).theta() for t in th]
    got = lie.wrap(th)
    np.testing.assert_allclose(np.abs(got[:2]), np.pi)  # ±π both mean π: keep one of them
    np.testing.assert_allclose(got[2:], want[2:], atol=1e-15)
    assert np.all((got > -np.pi) & (got <= np.pi))


def test_space_names_reads_every_type():
    v = gtsam.Values()
    v.insert(1, np.zeros(4))
    v.insert(2, gtsam.Point2(1, 2))
    v.insert(3, gtsam.Pose2())
    v.insert(4, gtsam.Pose3())
    v.insert(5, gtsam.Rot2(0.1))
    v.insert(6, gtsam.Rot3())
    v.insert(7, gtsam.Unit3())
    names = lie.space_names(v, [1, 2, 3, 4, 5, 6, 7])
    assert names == ["vector", "vector", "Pose2", "Pose3", "Rot2", "Rot3", "other"]
