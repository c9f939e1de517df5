"""Batched linear algebra for information-form Gaussians, batch axis *last*.

The GBP engine stores every batch of small matrices as ``(n, n, B)`` and vectors
as ``(n, B)``: each matrix entry is then one contiguous ``(B,)`` row, and the
loops below run over the (small) matrix dimension, never over the batch.
"""

from __future__ import annotations

import numpy as np

Array = np.ndarray

#: Relative pivot floor: a pivot below ``PIVOT_TOL * M_jj`` carries no new information.
PIVOT_TOL = 1e-12


def chol_solve(
    A: Array, Y: Array, tol: float = PIVOT_TOL, singular: str = "marginalise"
) -> tuple[Array, Array]:
    """Solve ``A X = Y`` for a batch of symmetric positive semi-definite ``A``.

    Args:
        A: ``(n, n, B)`` symmetric matrices (information matrices).
        Y: ``(n, k, B)`` right-hand sides.
        tol: relative pivot floor. A pivot below ``tol * A_jj`` means the
            direction carries (numerically) no information independent of the
            earlier ones.
        singular: what such a direction means. ``"marginalise"``: it is free
            (unit-less infinite variance): the pivot is floored to ``tol * A_jj``
            (1 where ``A_jj = 0``), the limit of integrating the direction out, as
            a Schur complement needs. ``"hold"``: it is held where it is: that
            component of the solution is zero (the right step for a mean update).

    Returns:
        ``X`` ``(n, k, B)`` and ``deficient`` ``(B,)``: True where a pivot was singular.
    """
    n, _, B = A.shape
    deficient = np.zeros(B, dtype=bool)
    L = [[None] * n for _ in range(n)]  # lower factor, rows of (B,)
    inv = [None] * n  # 1 / L_jj (0 for held directions)
    for j in range(n):
        d0 = A[j, j]
        s = d0.copy()
        for q in range(j):
            s -= L[j][q] * L[j][q]
        floor = tol * np.abs(d0)
        bad = ~(s > floor)
        if bad.any():
            deficient |= bad
            if singular == "hold":
                s = np.where(bad, 1.0, s)
            else:
                s = np.where(bad, np.where(d0 > 0, np.maximum(floor, 1e-300), 1.0), s)
        r = 1.0 / np.sqrt(s)
        if singular == "hold" and bad.any():
            r = np.where(bad, 0.0, r)
        inv[j] = r
        for i in range(j + 1, n):
            t = A[i, j].copy()
            for q in range(j):
                t -= L[i][q] * L[j][q]
            t *= r
            L[i][j] = t
    X = [None] * n
    for i in range(n):
        t = Y[i].copy()
        for q in range(i):
            t -= L[i][q] * X[q]
        t *= inv[i]
        X[i] = t
    for i in range(n - 1, -1, -1):
        t = X[i]
        for q in range(i + 1, n):
            t -= L[q][i] * X[q]
        t *= inv[i]
    return np.stack(X), deficient


def chol_inverse(A: Array, tol: float = PIVOT_TOL) -> tuple[Array, Array]:
    """Batched inverse ``(n, n, B)`` of SPD matrices ``A`` ``(n, n, B)``."""
    n, _, B = A.shape
    eye = np.broadcast_to(np.eye(n)[:, :, None], (n, n, B))
    return chol_solve(A, eye, tol)


def to_batch_last(M: Array) -> Array:
    """``(B, ...)`` → contiguous ``(..., B)``."""
    return np.ascontiguousarray(np.moveaxis(M, 0, -1))


def to_batch_first(M: Array) -> Array:
    """``(..., B)`` → contiguous ``(B, ...)``."""
    return np.ascontiguousarray(np.moveaxis(M, -1, 0))


def matvec(lam: Array, x: Array) -> Array:
    """Batched ``lam @ x``: ``(n, m, B) x (m, B) -> (n, B)``."""
    return (lam * x[None, :, :]).sum(1)


def schur_message(
    lam: Array, eta: Array, keep: Array, tol: float = PIVOT_TOL
) -> tuple[Array, Array]:
    """Marginalise a batch of Gaussians onto the ``keep`` dimensions (Schur complement).

    Args:
        lam: ``(D, D, B)`` information matrices.
        eta: ``(D, B)`` information vectors.
        keep: integer indices into ``D`` of the dimensions kept.

    Returns:
        ``lam_kk - lam_kr lam_rr^-1 lam_rk`` ``(k, k, B)`` and
        ``eta_k - lam_kr lam_rr^-1 eta_r`` ``(k, B)``.
    """
    D = lam.shape[0]
    keep = np.asarray(keep)
    rest = np.setdiff1d(np.arange(D), keep)
    l_kk = lam[np.ix_(keep, keep)]
    if rest.size == 0:
        return l_kk, eta[keep]
    nk = keep.size
    rhs = np.concatenate([lam[np.ix_(rest, keep)], eta[rest][:, None, :]], axis=1)
    X, _ = chol_solve(np.ascontiguousarray(lam[np.ix_(rest, rest)]), rhs, tol)
    l_kr = lam[np.ix_(keep, rest)]  # (k, r, B)
    out_lam = l_kk.copy()
    out_eta = eta[keep].copy()
    for j in range(rest.size):
        out_lam -= l_kr[:, j, None, :] * X[j, None, :nk, :]
        out_eta -= l_kr[:, j, :] * X[j, nk, :]
    return out_lam, out_eta
