"""Batched linear algebra for information-form Gaussians, batch axis *last*.

The GBP engine stores every batch of small matrices as ``(n, n, B)`` and vectors
as ``(n, B)``: each matrix entry is then one contiguous ``(B,)`` row, and the
loops below run over the (small) matrix dimension, never over the batch.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Protocol, TypeAlias

import numpy as np
import numpy.typing as npt

#: A batch of matrices, vectors or rows (float64).
Array: TypeAlias = npt.NDArray[np.float64]
#: A batch of flags.
BoolArray: TypeAlias = npt.NDArray[np.bool_]
#: Indices.
IntArray: TypeAlias = npt.NDArray[np.int64]
#: Rows of a batch of matrices: ``M[i][j]`` is one ``(B,)`` row.
Rows: TypeAlias = "Array | Sequence[Sequence[Array]]"


class Entries(Protocol):
    """Entries ``P[i, j]`` of a batch of matrices, one ``(B,)`` row each: a ``(D, D, B)``
    array or a rank-1 :class:`_Outer`."""

    def __getitem__(self, ij: tuple[int, int], /) -> Array: ...

#: Relative pivot floor: a pivot below ``PIVOT_TOL * M_jj`` carries no new information.
PIVOT_TOL = 1e-12

#: A belief's pivot below ``RANK_TOL`` times its largest diagonal entry is rounding noise.
RANK_TOL = 1e-9


def chol_solve(
    A: Array,
    Y: Array,
    tol: float = PIVOT_TOL,
    singular: str = "marginalise",
    rank_tol: float = 0.0,
) -> tuple[Array, BoolArray]:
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
        rank_tol: also treat a pivot below ``rank_tol`` times the matrix's largest
            diagonal entry as singular (rounding noise of a sum of low-rank terms;
            :data:`RANK_TOL` for beliefs), 0 = off.

    Returns:
        ``X`` ``(n, k, B)`` and ``deficient`` ``(B,)``: True where a pivot was singular.
    """
    n, _, B = A.shape
    if n >= WIDE:
        return _chol_wide_solve(A, Y, tol, singular, rank_tol)
    return _chol_rows_solve(A, n, B, [Y[i] for i in range(n)], tol, singular, rank_tol)


#: From this matrix size on, :func:`chol_solve` hands the matrices whose pivots all pass
#: its test to LAPACK and the others to a loop over columns (:func:`_chol_wide_solve`:
#: ``O(n)`` numpy calls instead of ``O(n³)``; the same pivots, floors and results to
#: rounding). Below it (every matrix of the planner) the row-at-a-time loop keeps its
#: exact numbers.
WIDE = 12


def _chol_wide_solve(
    A: Array, Y: Array, tol: float, singular: str, rank_tol: float
) -> tuple[Array, BoolArray]:
    """:func:`chol_solve` for ``n >= WIDE``: ``A`` ``(n, n, B)``, ``Y`` ``(n, k, B)``."""
    B = A.shape[2]
    Ab = np.ascontiguousarray(A.transpose(2, 0, 1))
    try:
        piv = np.diagonal(np.linalg.cholesky(Ab), axis1=1, axis2=2) ** 2  # (B, n)
    except np.linalg.LinAlgError:  # some matrix is not positive definite
        return _chol_cols_solve(A, Y, tol, singular, rank_tol)
    d0 = np.abs(np.diagonal(Ab, axis1=1, axis2=2))
    floor = tol * d0
    if rank_tol > 0.0:
        floor = np.maximum(floor, rank_tol * d0.max(axis=1, keepdims=True))
    good = np.all(piv > floor, axis=1)
    Yb = Y.transpose(2, 0, 1)
    if good.all():
        X = np.asarray(np.linalg.solve(Ab, Yb), dtype=np.float64).transpose(1, 2, 0)
        return X, np.zeros(B, dtype=bool)
    X = np.empty(Y.shape)
    deficient = np.zeros(B, dtype=bool)
    if good.any():
        X[..., good] = np.linalg.solve(Ab[good], Yb[good]).transpose(1, 2, 0)
    bad = ~good
    Ac, Yc = np.ascontiguousarray(A[..., bad]), np.ascontiguousarray(Y[..., bad])
    X[..., bad], deficient[bad] = _chol_cols_solve(Ac, Yc, tol, singular, rank_tol)
    return X, deficient


def _pivot_inverse(
    s: Array, d0: Array, tol: float, scale: Array | None, singular: str, deficient: BoolArray
) -> Array:
    """``1 / L_jj`` ``(B,)`` from the pivots ``s`` of column j (``d0``: the matrix's own
    diagonal entries): a pivot at or below ``tol |d0|`` (or ``scale``) marks its matrix in
    ``deficient`` (edited in place) and is held (``1 / L_jj = 0``) or floored."""
    floor = tol * np.abs(d0)
    if scale is not None:
        floor = np.maximum(floor, scale)
    bad = ~(s > floor)
    any_bad = np.count_nonzero(bad) > 0  # (a C call: ndarray.any costs more at these sizes)
    if any_bad:
        deficient |= bad
        if singular == "hold":
            s = np.where(bad, 1.0, s)
        else:
            s = np.where(bad, np.where(d0 > 0, np.maximum(floor, 1e-300), 1.0), s)
    r: Array = 1.0 / np.sqrt(s)
    if singular == "hold" and any_bad:
        r = np.where(bad, 0.0, r)
    return r


def _chol_cols_solve(
    A: Array, Y: Array, tol: float, singular: str, rank_tol: float
) -> tuple[Array, BoolArray]:
    """:func:`chol_solve` with each column of the factor computed in one call: ``A``
    ``(n, n, B)``, ``Y`` ``(n, k, B)`` (measured on a 24-dimensional ImuFactor's Schur
    complements, batch of 4: 6 ms a solve row by row)."""
    n, _, B = A.shape
    deficient = np.zeros(B, dtype=bool)
    diag = np.abs(np.einsum("iib->ib", A))
    scale: Array | None = rank_tol * diag.max(axis=0) if rank_tol > 0.0 else None
    L = np.zeros((n, n, B))
    inv = np.empty((n, B))
    for j in range(n):
        d0 = A[j, j]
        s = d0 - np.einsum("qb,qb->b", L[j, :j], L[j, :j])
        r = _pivot_inverse(s, d0, tol, scale, singular, deficient)
        inv[j] = r
        L[j + 1 :, j] = (A[j + 1 :, j] - np.einsum("iqb,qb->ib", L[j + 1 :, :j], L[j, :j])) * r
    X = np.empty(Y.shape)
    for i in range(n):
        X[i] = (Y[i] - np.einsum("qb,qkb->kb", L[i, :i], X[:i])) * inv[i]
    for i in range(n - 1, -1, -1):
        X[i] = (X[i] - np.einsum("qb,qkb->kb", L[i + 1 :, i], X[i + 1 :])) * inv[i]
    return X, deficient


def _chol_rows_solve(
    A: Rows,
    n: int,
    B: int,
    Y: list[Array],
    tol: float,
    singular: str,
    rank_tol: float = 0.0,
) -> tuple[Array, BoolArray]:
    """:func:`chol_solve` on matrix entries ``A[i][j]`` (``(B,)`` rows: an ``(n, n, B)``
    array, or nested lists of a packed one's rows) and right-hand-side rows ``Y[i]``
    (``(k, B)`` or ``(B,)``, consumed)."""
    deficient = np.zeros(B, dtype=bool)
    scale = None
    if rank_tol > 0.0:
        scale = np.abs(A[0][0])
        for j in range(1, n):
            scale = np.maximum(scale, np.abs(A[j][j]))
        scale = rank_tol * scale
    L: list[list[Array]] = [[] for _ in range(n)]  # lower factor, rows of (B,): L[i][j], j < i
    inv: list[Array] = []  # 1 / L_jj (0 for held directions)
    for j in range(n):
        d0 = A[j][j]
        s = d0.copy()
        for q in range(j):
            s -= L[j][q] * L[j][q]
        r = _pivot_inverse(s, d0, tol, scale, singular, deficient)
        inv.append(r)
        for i in range(j + 1, n):
            t = A[i][j].copy()
            for q in range(j):
                t -= L[i][q] * L[j][q]
            t *= r
            L[i].append(t)  # L[i][j]
    X: list[Array] = []
    for i in range(n):
        t = Y[i].copy()
        for q in range(i):
            t -= L[i][q] * X[q]
        t *= inv[i]
        X.append(t)
    for i in range(n - 1, -1, -1):
        t = X[i]
        for q in range(i + 1, n):
            t -= L[q][i] * X[q]
        t *= inv[i]
    return np.stack(X), deficient


def chol_inverse(A: Array, tol: float = PIVOT_TOL) -> tuple[Array, BoolArray]:
    """Batched inverse ``(n, n, B)`` of SPD matrices ``A`` ``(n, n, B)``."""
    n, _, B = A.shape
    eye = np.broadcast_to(np.eye(n)[:, :, None], (n, n, B))
    return chol_solve(A, eye, tol)


def matvec(lam: Array, x: Array) -> Array:
    """Batched ``lam @ x``: ``(n, m, B) x (m, B) -> (n, B)``."""
    out: Array = (lam * x[None, :, :]).sum(1)
    return out


def schur_message(
    lam: Array, eta: Array, keep: IntArray | Sequence[int], tol: float = PIVOT_TOL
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
    if rest.size >= WIDE:  # one call (the loop below keeps the planner's exact numbers)
        wide_lam: Array = l_kk - np.einsum("kjb,jlb->klb", l_kr, X[:, :nk])
        wide_eta: Array = eta[keep] - np.einsum("kjb,jb->kb", l_kr, X[:, nk])
        return wide_lam, wide_eta
    out_lam = l_kk.copy()
    out_eta = eta[keep].copy()
    for j in range(rest.size):
        out_lam -= l_kr[:, j, None, :] * X[j, None, :nk, :]
        out_eta -= l_kr[:, j, :] * X[j, nk, :]
    return out_lam, out_eta


@functools.cache
def tri_index(n: int) -> tuple[IntArray, IntArray, IntArray]:
    """Packed upper-triangle layout of symmetric ``(n, n)`` matrices.

    Returns ``(iu, ju, full)``: row and column of each packed entry (row-major
    upper triangle, ``n (n + 1) / 2`` of them) and the ``(n, n)`` packed index of
    every full entry, so that ``packed = A[iu, ju]`` and ``A = packed[full]``.
    """
    iu, ju = np.triu_indices(n)
    full = np.zeros((n, n), dtype=np.int64)
    full[iu, ju] = np.arange(iu.size)
    full[ju, iu] = np.arange(iu.size)
    for x in (iu, ju, full):
        x.setflags(write=False)
    return iu, ju, full


def schur_rows(
    P: Array,
    q: Array,
    s0: int,
    ds: int,
    r0: int,
    dr: int,
    C: Array,
    c: Array,
    tol: float = PIVOT_TOL,
    out_lam: Array | None = None,
) -> tuple[Array, Array]:
    """Binary-factor message onto slot ``s`` with the other slot ``r`` marginalised.

    ``Λ = P_ss − P_sr M⁻¹ P_rs``, ``η = q_s − P_sr M⁻¹ (q_r + c)`` with
    ``M = P_rr + C``, computed row by row (each entry one ``(B,)`` row): with the
    Cholesky factor ``M = L Lᵀ`` (pivots floored as ``chol_solve``'s
    ``"marginalise"``), ``W = L⁻¹ P_rs`` and ``y = L⁻¹ (q_r + c)``, so
    ``Λ = P_ss − Wᵀ W`` (only its upper triangle is formed) and ``η = q_s − Wᵀ y``.
    No back substitution, no ``(n, n, B)`` temporaries.

    Args:
        P: ``(D, D, B)`` potentials; ``q``: ``(D, B)``.
        s0: first index of slot ``s`` in ``D``; ``ds``: its dimension.
        r0: first index of slot ``r`` in ``D``; ``dr``: its dimension.
        C: ``(T_r, B)`` packed (upper-triangle, :func:`tri_index`) symmetric
            incoming precision on ``r``; ``c``: ``(dr, B)`` its information vector.
        out_lam: optional ``(T_s, B)`` buffer for the packed result.

    Returns:
        packed ``Λ`` ``(T_s, B)`` and ``η`` ``(ds, B)``.
    """
    B = P.shape[2]
    L, inv = _chol_rows(P, r0, dr, C, tol)
    # forward substitution: W = L^-1 [P_rs | q_r + c] (dr x (ds + 1)), every column of a
    # row at once (the same operations, entry by entry, as one column at a time)
    W: list[Array] = []  # W[i]: (ds + 1, B)
    for i in range(dr):
        src = np.empty((ds + 1, B))
        src[:ds] = P[r0 + i, s0 : s0 + ds]
        np.add(q[r0 + i], c[i], out=src[ds])
        if i:
            t = L[i][0] * W[0]
            for k in range(1, i):
                t += L[i][k] * W[k]
            np.subtract(src, t, out=t)
            t *= inv[i]
        else:
            t = src
            t *= inv[0]
        W.append(t)
    T = ds * (ds + 1) // 2
    lam = np.empty((T, B)) if out_lam is None else out_lam
    eta = np.empty((ds, B))
    k = 0
    for a in range(ds):
        # entries (a, a..ds-1) of Wᵀ W, then (Wᵀ y)_a: summed over i in order
        n = ds + 1 - a
        dst = W[0][a] * W[0][a:]
        if dr > 1:
            tmp = np.empty((n, B))
            for i in range(1, dr):
                np.multiply(W[i][a], W[i][a:], out=tmp)
                dst += tmp
        np.subtract(P[s0 + a, s0 + a : s0 + ds], dst[: n - 1], out=lam[k : k + n - 1])
        np.subtract(q[s0 + a], dst[n - 1], out=eta[a])
        k += n - 1
    return lam, eta


def _chol_rows(
    P: Entries,
    r0: int,
    dr: int,
    C: Array,
    tol: float,
    order: Sequence[int] | None = None,
    support: Sequence[int] | None = None,
) -> tuple[list[list[Array]], list[Array]]:
    """Rows of the Cholesky factor of ``M = P[r, r] + C`` (``C`` packed), as
    ``chol_solve``'s ``"marginalise"``: ``L[i][j]`` (``i > j``) and ``1 / L_jj``.
    ``P``: an array or the rank-1 :class:`_Outer` (``P = v vᵀ``, its entries formed on
    the fly). ``order``: the slot's coordinates in pivot order (default ``0 .. dr-1``;
    ``L`` is indexed by pivot); ``support``: coordinates outside it have zero ``P``
    entries (none are formed)."""
    fr = tri_index(dr)[2]
    order = list(range(dr)) if order is None else list(order)
    on = None if support is None else {int(i) for i in support}

    def entry(i: int, j: int) -> Array:  # M[i, j] for slot coordinates i, j (a new array)
        if on is not None and not (i in on and j in on):
            out: Array = C[fr[i, j]].copy()
        else:
            out = P[r0 + i, r0 + j] + C[fr[i, j]]
        return out

    L: list[list[Array]] = [[] for _ in range(dr)]  # L[i][j], j < i
    inv: list[Array] = []
    for j in range(dr):
        oj = order[j]
        d0 = entry(oj, oj)
        if j:
            t = L[j][0] * L[j][0]
            for k in range(1, j):
                t += L[j][k] * L[j][k]
            s = d0 - t
        else:
            s = d0.copy()
        floor = np.abs(d0)
        floor *= tol
        good = s > floor
        if np.count_nonzero(good) != good.size:
            s = np.where(good, s, np.where(d0 > 0, np.maximum(floor, 1e-300), 1.0))
        np.sqrt(s, out=s)
        r = np.divide(1.0, s, out=s)
        inv.append(r)
        for i in range(j + 1, dr):
            t = entry(order[i], oj)
            for k in range(j):
                t -= L[i][k] * L[j][k]
            t *= r
            L[i].append(t)  # L[i][j]
    return L, inv


def _forward(
    L: list[list[Array]], inv: list[Array], src: list[Array], first: int = 0
) -> list[Array]:
    """Rows ``first ..`` of ``L⁻¹ src`` (``src``: ``(B,)`` rows) by forward substitution,
    for a right-hand side that is zero before row ``first`` (those rows are zero and not
    formed: ``out[i - first]`` is row ``i``)."""
    out: list[Array] = []
    for i in range(first, len(src)):
        if i > first:
            t = L[i][first] * out[0]
            for k in range(first + 1, i):
                t += L[i][k] * out[k - first]
            np.subtract(src[i], t, out=t)
            t *= inv[i]
        else:
            t = src[i] * inv[i]
        out.append(t)
    return out


class _Outer:
    """``P[i, j] = v[i] * v[j]`` (one ``(B,)`` row per entry), for rank-1 potentials."""

    def __init__(self, v: Array) -> None:
        self.v = v

    def __getitem__(self, ij: tuple[int, int], /) -> Array:
        out: Array = self.v[ij[0]] * self.v[ij[1]]
        return out


def schur_rows_rank1(
    P: Array | None,
    q: Array,
    v: Array,
    s0: int,
    ds: int,
    r0: int,
    dr: int,
    C: Array,
    c: Array,
    tol: float = PIVOT_TOL,
) -> tuple[Array, Array]:
    """:func:`schur_rows` for a rank-1 potential ``P = v vᵀ`` (a scalar residual).

    With ``w = L⁻¹ v_r`` (``M = P_rr + C = L Lᵀ``) and ``y = L⁻¹ (q_r + c)``,
    ``W = w v_sᵀ``, so ``Λ = P_ss − (wᵀw) v_s v_sᵀ`` and ``η = q_s − (wᵀy) v_s``:
    the Sherman–Morrison form ``λ/(1 + λ s) j_s j_sᵀ`` (``s = j_rᵀ C⁻¹ j_r``), with
    singular directions of ``C`` floored exactly like the generic path.
    ``P=None``: its entries are formed from ``v`` (``v_i v_j``, the same numbers).
    """
    B = v.shape[1]
    entries: Entries = _Outer(v) if P is None else P
    L, inv = _chol_rows(entries, r0, dr, C, tol)
    w = _forward(L, inv, [v[r0 + i] for i in range(dr)])
    y = _forward(L, inv, [q[r0 + i] + c[i] for i in range(dr)])
    u = w[0] * w[0]
    z = w[0] * y[0]
    for i in range(1, dr):
        u += w[i] * w[i]
        z += w[i] * y[i]
    T = ds * (ds + 1) // 2
    lam = np.empty((T, B))
    eta = np.empty((ds, B))
    k = 0
    for a in range(ds):
        ua = u * v[s0 + a]
        for b in range(a, ds):
            np.multiply(ua, v[s0 + b], out=lam[k])
            np.subtract(entries[s0 + a, s0 + b], lam[k], out=lam[k])
            k += 1
        np.multiply(z, v[s0 + a], out=eta[a])
        np.subtract(q[s0 + a], eta[a], out=eta[a])
    return lam, eta


def schur_rows_rank1_support(
    q: Array,
    v: Array,
    s0: int,
    ds: int,
    r0: int,
    dr: int,
    C: Array,
    c: Array,
    support_s: Sequence[int],
    support_r: Sequence[int],
    tol: float = PIVOT_TOL,
) -> tuple[Array, Array]:
    """:func:`schur_rows_rank1` for a potential whose ``v`` is zero outside a support.

    ``support_s`` / ``support_r``: the coordinates (within each slot) where ``v`` may be
    non-zero (an inter-robot factor's Jacobian touches positions only). The Cholesky
    factor of ``M = C + v_r v_rᵀ`` is taken with the other coordinates of ``r`` first:
    there ``M`` is ``C`` and ``L⁻¹ v_r`` is zero, so only the support's rows of ``w``
    are formed, and the message's precision is zero outside ``support_s`` (``η`` there
    is ``q_s``). The message of :func:`schur_rows_rank1` (to rounding; pivots are
    floored the same way, in this order) with fewer operations.
    """
    B = v.shape[1]
    sup_r = [int(i) for i in support_r]
    order = [i for i in range(dr) if i not in sup_r] + sup_r
    n_free = dr - len(sup_r)
    L, inv = _chol_rows(_Outer(v), r0, dr, C, tol, order=order, support=sup_r)
    # forward substitution in the permuted order: w = L⁻¹ v_r (zero on the free
    # coordinates, which come first: not formed), y = L⁻¹ (q_r + c)
    y = _forward(L, inv, [q[r0 + oi] + c[oi] for oi in order])
    w = _forward(L, inv, [v[r0 + oi] for oi in order], n_free)  # w[i - n_free]: row i
    if n_free < dr:
        u = w[0] * w[0]
        z = w[0] * y[n_free]
        for i in range(n_free + 1, dr):
            u += w[i - n_free] * w[i - n_free]
            z += w[i - n_free] * y[i]
    else:
        u = z = np.zeros(B)
    T = ds * (ds + 1) // 2
    lam = np.zeros((T, B))
    eta = np.empty((ds, B))
    sup_s = {int(i) for i in support_s}
    fs = tri_index(ds)[2]
    for a in range(ds):
        if a not in sup_s:
            eta[a] = q[s0 + a]
            continue
        va = v[s0 + a]
        for b in range(a, ds):
            if b in sup_s:
                # v_a v_b - u v_a v_b, as the dense kernel forms it
                np.multiply(va, v[s0 + b], out=lam[fs[a, b]])
                lam[fs[a, b]] -= (u * va) * v[s0 + b]
        np.multiply(z, va, out=eta[a])
        np.subtract(q[s0 + a], eta[a], out=eta[a])
    return lam, eta


def newton_step_packed(
    lam: Array, eta: Array, mean: Array, tol: float = PIVOT_TOL, rank_tol: float = RANK_TOL
) -> tuple[Array, BoolArray]:
    """The Newton step ``Λ⁻¹ (η − Λ μ)`` of a batch of beliefs in packed form.

    ``lam`` ``(T, B)`` packed precisions (:func:`tri_index` order), ``eta`` and
    ``mean`` ``(d, B)``. The numbers of ``chol_solve(Λ, η − Λ μ, tol, "hold")`` (a
    direction without information is held where it is), read straight from the
    packed rows: no ``(d, d, B)`` matrices are formed. Returns the step ``(d, B)`` and
    ``deficient`` ``(B,)``.
    """
    d, B = mean.shape
    full = tri_index(d)[2]
    A = [[lam[full[i, j]] for j in range(d)] for i in range(d)]
    resid = []
    for i in range(d):
        r = eta[i] - A[i][0] * mean[0]
        for j in range(1, d):
            r -= A[i][j] * mean[j]
        resid.append(r)
    return _chol_rows_solve(A, d, B, resid, tol, "hold", rank_tol)
