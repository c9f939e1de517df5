"""Shared helpers for the factor tests: numerical Jacobians and GTSAM comparisons."""

from __future__ import annotations

from collections.abc import Sequence

import gtsam
import numpy as np

from gbp_gtsam.factors.kind import FactorKind

BATCHES = (1, 7, 1000)


def numerical_jacobians(
    kind: FactorKind, xs: Sequence[np.ndarray], params: dict, eps: float = 1e-6
) -> tuple[np.ndarray, ...]:
    """Central-difference ``de/dx_i`` ``(B, m, d_i)`` of ``kind.error``, batched."""
    out = []
    for i, x in enumerate(xs):
        b, d = x.shape
        cols = []
        for k in range(d):
            step = np.zeros((b, d))
            step[:, k] = eps
            plus = list(xs)
            minus = list(xs)
            plus[i] = x + step
            minus[i] = x - step
            ep = kind.error(tuple(plus), params)[0]
            em = kind.error(tuple(minus), params)[0]
            cols.append((ep - em) / (2 * eps))
        out.append(np.stack(cols, axis=2))
    return tuple(out)


def instance_params(params: dict, b: int) -> dict:
    return {k: np.asarray(v)[b] for k, v in params.items()}


def gtsam_information_form(
    factor: gtsam.NonlinearFactor, keys: Sequence[int], xs: Sequence[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """``(AᵀA, Aᵀ(A x0 + b))`` of ``factor.linearize`` at the stacked ``xs`` (one instance)."""
    values = gtsam.Values()
    for k, x in zip(keys, xs, strict=True):
        values.insert(k, np.asarray(x, dtype=float))
    A, rhs = factor.linearize(values).jacobian()
    x0 = np.concatenate([np.asarray(x, dtype=float) for x in xs])
    return A.T @ A, A.T @ (A @ x0 + rhs)


def assert_custom_factor_matches_kernel(
    kind: FactorKind,
    xs: Sequence[np.ndarray],
    params: dict,
    instances: Sequence[int] | None = None,
    rtol: float = 1e-9,
) -> None:
    """The CustomFactor's linearisation equals ``kind.linearize`` for the given instances."""
    lin = kind.linearize(xs, params)
    batch = xs[0].shape[0]
    keys = [gtsam.symbol("x", i) for i in range(len(xs))]
    for b in instances if instances is not None else range(batch):
        factor = kind.custom_factor(keys, **instance_params(params, b))
        lam, eta = gtsam_information_form(factor, keys, [x[b] for x in xs])
        scale = max(np.abs(lam).max(), 1.0)
        np.testing.assert_allclose(lam, lin.lam[b], rtol=rtol, atol=rtol * scale)
        escale = max(np.abs(eta).max(), 1.0)
        np.testing.assert_allclose(eta, lin.eta[b], rtol=rtol, atol=rtol * escale)


def assert_shapes(kind: FactorKind, xs: Sequence[np.ndarray], params: dict) -> None:
    batch = xs[0].shape[0]
    m = kind.residual_dim
    e, jacs = kind.checked_error(xs, params)
    assert e.shape == (batch, m)
    assert [j.shape for j in jacs] == [(batch, m, d) for d in kind.dims]
    lin = kind.linearize(xs, params)
    D = sum(kind.dims)
    assert lin.eta.shape == (batch, D)
    assert lin.lam.shape == (batch, D, D)
    assert lin.active.shape == (batch,)
    assert lin.error.shape == (batch,)
    assert np.all(np.isfinite(lin.lam)) and np.all(np.isfinite(lin.eta))
