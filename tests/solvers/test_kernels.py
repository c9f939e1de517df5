"""The engine's row-wise message kernels against dense references."""

from __future__ import annotations

import numpy as np
import pytest

from gbp_gtsam.gaussian import (
    chol_solve,
    newton_step_packed,
    schur_message,
    schur_rows,
    schur_rows_rank1,
    schur_rows_rank1_support,
    tri_index,
)


def _random_case(rng, ds, dr, B, rank1, c_rank):
    D = ds + dr
    if rank1:
        v = rng.normal(size=(D, B))
        P = v[:, None, :] * v[None, :, :]
    else:
        A = rng.normal(size=(D + 2, D, B))
        P = np.einsum("kib,kjb->ijb", A, A)
        v = None
    # physical information vectors: in the range of their precisions
    q = np.einsum("ijb,jb->ib", P, rng.normal(size=(D, B)))
    G = rng.normal(size=(c_rank, dr, B))
    Cfull = np.einsum("kib,kjb->ijb", G, G)
    iu, ju, _ = tri_index(dr)
    c = np.einsum("ijb,jb->ib", Cfull, rng.normal(size=(dr, B)))
    return P, q, v, Cfull, Cfull[iu, ju], c


def _reference(P, q, Cfull, c, ds):
    """Schur complement of the full (D, D) product with the generic chol_solve path."""
    lam = P.copy()
    eta = q.copy()
    lam[ds:, ds:] += Cfull
    eta[ds:] += c
    return schur_message(lam, eta, np.arange(ds))


@pytest.mark.parametrize("ds,dr", [(4, 4), (2, 3), (3, 1), (1, 2)])
@pytest.mark.parametrize("c_rank", [0, 1, 6])
def test_schur_rows_matches_schur_message(ds, dr, c_rank):
    rng = np.random.default_rng(ds * 10 + dr + c_rank)
    P, q, _, Cfull, C, c = _random_case(rng, ds, dr, 64, False, c_rank)
    lam, eta = schur_rows(P, q, 0, ds, ds, dr, C, c)
    ref_lam, ref_eta = _reference(P, q, Cfull, c, ds)
    iu, ju, full = tri_index(ds)
    scale = np.abs(P).max()
    np.testing.assert_allclose(lam[full], ref_lam, atol=1e-9 * scale, rtol=1e-9)
    np.testing.assert_allclose(eta, ref_eta, atol=1e-9 * scale, rtol=1e-9)


@pytest.mark.parametrize("ds,dr", [(4, 4), (2, 3), (3, 1)])
@pytest.mark.parametrize("c_rank", [0, 1, 2, 6])
def test_rank1_kernel_matches_generic(ds, dr, c_rank):
    """Sherman–Morrison path equals the generic one, singular incoming messages included."""
    rng = np.random.default_rng(100 + ds * 10 + dr + c_rank)
    P, q, v, _, C, c = _random_case(rng, ds, dr, 64, True, c_rank)
    # the slot order of the potential does not matter: send to the second slot too
    for s0, r0, d_s, d_r in ((0, ds, ds, dr), (dr, 0, ds, dr)):
        if s0:  # permute so that the receiving slot is second
            perm = np.r_[ds : ds + dr, 0:ds]
            Pp, qp, vp = P[np.ix_(perm, perm)], q[perm], v[perm]
        else:
            Pp, qp, vp = P, q, v
        lam, eta = schur_rows_rank1(Pp, qp, vp, s0, d_s, r0, d_r, C, c)
        ref_lam, ref_eta = schur_rows(Pp, qp, s0, d_s, r0, d_r, C, c)
        scale = np.abs(P).max()
        np.testing.assert_allclose(lam, ref_lam, atol=1e-9 * scale, rtol=1e-9)
        np.testing.assert_allclose(eta, ref_eta, atol=1e-9 * scale, rtol=1e-9)


@pytest.mark.parametrize(
    "ds,dr,sup_s,sup_r",
    [(4, 4, (0, 1), (0, 1)), (4, 4, (1, 3), (2,)), (3, 2, (0, 1, 2), (0, 1)), (2, 3, (), (1,))],
)
@pytest.mark.parametrize("c_rank", [0, 1, 2, 6])
def test_rank1_support_kernel_matches_dense(ds, dr, sup_s, sup_r, c_rank):
    """A potential zero outside a support: the support kernel gives the dense message,
    singular incoming messages (no information at all, or none on the free
    coordinates) included."""
    rng = np.random.default_rng(200 + ds * 10 + dr + c_rank + len(sup_r))
    _, _, v, _, C, c = _random_case(rng, ds, dr, 64, True, c_rank)
    mask = np.zeros(ds + dr, dtype=bool)
    mask[list(sup_s)] = True
    mask[[ds + i for i in sup_r]] = True
    v = np.where(mask[:, None], v, 0.0)
    q = v * rng.normal(size=v.shape[1])  # a rank-1 potential's η is along v
    lam, eta = schur_rows_rank1_support(q, v, 0, ds, ds, dr, C, c, sup_s, sup_r)
    ref_lam, ref_eta = schur_rows_rank1(None, q, v, 0, ds, ds, dr, C, c)
    scale = max(np.abs(v).max() ** 2, 1.0)
    np.testing.assert_allclose(lam, ref_lam, atol=1e-9 * scale, rtol=1e-9)
    np.testing.assert_allclose(eta, ref_eta, atol=1e-9 * scale, rtol=1e-9)
    iu, ju, _ = tri_index(ds)
    off = [k for k in range(iu.size) if iu[k] not in sup_s or ju[k] not in sup_s]
    assert np.all(lam[off] == 0.0)  # exactly zero off the support


def test_rank1_sherman_morrison_formula():
    """``λ/(1 + λ s) j_s j_sᵀ`` with ``s = j_rᵀ C⁻¹ j_r`` for an invertible ``C``."""
    rng = np.random.default_rng(7)
    B, ds, dr = 16, 4, 4
    j = rng.normal(size=(ds + dr, B))
    lam_scalar = rng.uniform(0.5, 5.0, size=B)
    v = j * np.sqrt(lam_scalar)
    P = v[:, None, :] * v[None, :, :]
    G = rng.normal(size=(dr + 2, dr, B))
    Cfull = np.einsum("kib,kjb->ijb", G, G)
    iu, ju, full = tri_index(dr)
    c = rng.normal(size=(dr, B))
    lam, _ = schur_rows_rank1(P, rng.normal(size=(ds + dr, B)), v, 0, ds, ds, dr, Cfull[iu, ju], c)
    X, _ = chol_solve(Cfull, j[ds:, None, :])
    s = (j[ds:] * X[:, 0]).sum(0)
    expect = (lam_scalar / (1 + lam_scalar * s)) * j[:ds, None, :] * j[None, :ds, :]
    np.testing.assert_allclose(lam[tri_index(ds)[2]], expect, rtol=1e-9, atol=1e-12)


def test_engine_rank1_path_matches_generic_path():
    """GBP with inter-robot (scalar-residual) factors: the rank-1 path changes nothing."""
    import gtsam

    from gbp_gtsam.factors import InterRobotFactor
    from gbp_gtsam.solvers import GBPEngine, analyse

    graph, initial = gtsam.NonlinearFactorGraph(), gtsam.Values()
    noise = gtsam.noiseModel.Isotropic.Sigma(4, 0.5)
    rng = np.random.default_rng(3)
    keys = [gtsam.symbol("r", i) for i in range(6)]
    for i, key in enumerate(keys):
        state = np.r_[0.4 * i + 0.1 * rng.normal(size=2), rng.normal(size=2)]
        graph.add(gtsam.PriorFactorVector(key, state, noise))
        initial.insert(key, state)
    ir = InterRobotFactor(sigma=0.2)
    for i in range(5):
        graph.add(ir.custom_factor([keys[i], keys[i + 1]], d_safe=1.0))
    graph.add(ir.custom_factor([keys[0], keys[5]], d_safe=5.0))  # a loop
    variables, groups = analyse(graph, initial)
    fast = GBPEngine(variables, groups)
    slow = GBPEngine(variables, groups)
    assert any(gs.rank1 for gs in fast.groups)
    for gs in slow.groups:
        gs.rank1 = False
    for _ in range(40):
        fast.iterate()
        slow.iterate()
    for key in keys:
        np.testing.assert_allclose(
            fast.values().atVector(key), slow.values().atVector(key), atol=1e-10
        )
    assert any(gs.rank1 for gs in fast.groups)  # stayed on: the potentials are rank 1


@pytest.mark.parametrize("d,rank", [(4, 6), (4, 2), (3, 0), (1, 1)])
def test_packed_newton_step_matches_chol_solve(d, rank):
    """The packed Newton step = chol_solve on the unpacked matrices ("hold": directions
    without information stay put), singular beliefs included."""
    rng = np.random.default_rng(300 + 10 * d + rank)
    B = 40
    G = rng.normal(size=(rank, d, B))
    A = np.einsum("kib,kjb->ijb", G, G)
    A[:, :, :3] *= 1e30  # anchored beliefs (a pose factor's precision)
    iu, ju, _ = tri_index(d)
    eta = np.einsum("ijb,jb->ib", A, rng.normal(size=(d, B)))
    mean = rng.normal(size=(d, B))
    step, bad = newton_step_packed(np.ascontiguousarray(A[iu, ju]), eta, mean)
    resid = eta - np.einsum("ijb,jb->ib", A, mean)
    ref, ref_bad = chol_solve(A, resid[:, None, :], singular="hold")
    assert np.array_equal(bad, ref_bad)
    assert bad.any() == (rank < d)
    np.testing.assert_allclose(step, ref[:, 0], rtol=1e-12, atol=1e-12 * np.abs(ref).max())


def test_support_clean_matches_clean():
    """Cancellation-noise cleaning restricted to a support gives clean's result."""
    from gbp_gtsam.solvers.engine.noise import clean as _clean
    from gbp_gtsam.solvers.engine.updates.support import clean_support as _clean_support

    rng = np.random.default_rng(9)
    d, B = 4, 30
    iu, ju, full = tri_index(d)
    support = np.array([0, 1])
    lam = np.zeros((iu.size, B))
    on = [k for k in range(iu.size) if iu[k] in support and ju[k] in support]
    lam[on] = rng.normal(size=(len(on), B))
    lam[on, :10] *= 1e-14  # noise: cleaned to zero, and the η there goes with it
    eta = np.zeros((d, B))
    eta[support] = rng.normal(size=(2, B))
    thr = np.full(B, 1e-12)
    l1, l2 = lam.copy(), lam.copy()
    e1 = _clean(l1, eta.copy(), thr, full)
    e2 = _clean_support(l2, eta.copy(), thr, full, support)
    assert np.array_equal(l1, l2) and np.array_equal(e1, e2)
    assert not l1[:, :10].any() and not e1[:, :10].any()


def test_affine_blocks_and_their_sums():
    """Regular blocks of targets (a chain's slots) are found exactly, and summing through
    their strided views equals the scatter-add."""
    from gbp_gtsam.solvers.engine.layout import affine_blocks as _affine_blocks
    from gbp_gtsam.solvers.engine.layout import scatter_sum as _scatter_sum

    N, K = 5, 7
    V = N * K
    slot0 = (np.arange(N)[:, None] * K + np.arange(K - 1)).ravel()
    slot1 = slot0 + 1
    assert _affine_blocks(slot0, V) == (0, N, K - 1, K)
    assert _affine_blocks(slot1, V) == (1, N, K - 1, K)
    assert _affine_blocks(slot0[::-1].copy(), V) is None
    assert _affine_blocks(np.array([0, 1, 3, 4, 7]), V) is None
    assert _affine_blocks(slot0, V + 1) is None  # the blocks must tile the variables
    rng = np.random.default_rng(2)
    msg = rng.normal(size=(3, slot1.size))
    start, n1, n2, stride = _affine_blocks(slot1, V)
    out = np.zeros((3, V))
    out.reshape(3, n1, stride)[:, :, start : start + n2] += msg.reshape(3, n1, n2)
    np.testing.assert_array_equal(out, _scatter_sum(msg, slot1, V))


@pytest.mark.parametrize("singular", ["marginalise", "hold"])
@pytest.mark.parametrize("rank_tol", [0.0, 1e-9])
def test_wide_column_cholesky_matches_the_row_loop_and_numpy(singular, rank_tol):
    """From ``WIDE`` dimensions on, ``chol_solve`` works a column at a time: on full-rank
    matrices it solves like numpy, and on rank-deficient ones (some of a batch) it flags
    and floors or holds the same directions as the row loop, to rounding."""
    from gbp_gtsam.gaussian import WIDE, _chol_rows_solve

    rng = np.random.default_rng(5)
    n, k, B = WIDE + 6, 3, 7
    G = rng.normal(size=(n + 3, n, B))
    G[n // 2 :, :, :2] = 0.0  # two of the batch: rank n // 2 (a free block)
    G[:, 4, 2] = G[:, 1, 2]  # one with a repeated column: singular at its 5th pivot
    # one positive definite (LAPACK factorises it) with a 5th pivot of 1e-16 relative
    G[:, 4, 3] = G[:, 1, 3] + 1e-8 * rng.normal(size=n + 3)
    A = np.einsum("kib,kjb->ijb", G, G)
    Y = rng.normal(size=(n, k, B))
    # "marginalise" floors each of the free block's n // 2 pivots to 1e-12 of its diagonal,
    # and the floors compound down the block past 1e308 in both kernels, in the flagged
    # matrices only: numpy's overflow warnings are expected here. (No solver was seen to
    # reach such a block: plain solve_gbp on GTSAM's IMU graph, 23 of its 27 variables
    # uninformed, runs without a warning under warnings-as-errors.)
    def quiet():
        return np.errstate(over="ignore", invalid="ignore")

    for batch in (slice(3, B), slice(4, B), slice(0, B)):  # mixed, all regular, all
        with quiet():
            X, bad = chol_solve(A[..., batch], Y[..., batch], singular=singular, rank_tol=rank_tol)
            Xr, badr = _chol_rows_solve(
                A[..., batch], n, X.shape[2], [Y[i, :, batch] for i in range(n)], 1e-12,
                singular, rank_tol,
            )
        np.testing.assert_array_equal(bad, badr)
        regular = ~badr
        np.testing.assert_allclose(X[..., regular], Xr[..., regular], rtol=1e-9)
    with quiet():
        X, bad = chol_solve(A, Y, singular=singular, rank_tol=rank_tol)
        rows = [Y[i] for i in range(n)]
        X_rows, bad_rows = _chol_rows_solve(A, n, B, rows, 1e-12, singular, rank_tol)
    np.testing.assert_array_equal(bad, bad_rows)
    assert bad.tolist() == [True] * 4 + [False] * (B - 4)
    # (floored pivots of "marginalise" amplify rounding by 1e12: only the flags compare)
    cmp = slice(0, B) if singular == "hold" else slice(4, B)
    np.testing.assert_allclose(
        X[..., cmp], X_rows[..., cmp], rtol=1e-9, atol=1e-9 * np.abs(X_rows[..., cmp]).max()
    )
    for b in range(4, B):  # full rank: numpy's solve
        np.testing.assert_allclose(X[..., b], np.linalg.solve(A[..., b], Y[..., b]), rtol=1e-8)
    if singular == "hold":  # held directions: those components of the step are zero
        assert np.all(X[n // 2 :, :, :2] == 0.0)


@pytest.mark.parametrize("D, m", [(12, 6), (6, 3), (3, 1)])
@pytest.mark.parametrize("shifted", [False, True])
def test_small_batch_potentials_match_the_row_loop_and_numpy(D, m, shifted):
    """Up to ``_SMALL_BATCH`` factors the potentials come from einsum, beyond it from the
    row loop: the same numbers (against a dense ``AᵀA``, ``Aᵀ(A x0 + b)`` too)."""
    from gbp_gtsam.factors.builtin import _SMALL_BATCH, potentials_from_whitened

    rng = np.random.default_rng(D + m)
    B = _SMALL_BATCH + 5
    A, b = rng.normal(size=(m, D, B)), rng.normal(size=(m, B))
    x0 = rng.normal(size=(D, B)) if shifted else None
    eta_big, lam_big, err_big = potentials_from_whitened(A, b, x0, None)
    few = slice(0, 5)
    eta, lam, err = potentials_from_whitened(
        A[:, :, few].copy(), b[:, few].copy(), None if x0 is None else x0[:, few].copy(), None
    )
    np.testing.assert_allclose(lam, lam_big[:, :, few], rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(eta, eta_big[:, few], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(err, err_big[few])
    assert np.array_equal(lam, np.swapaxes(lam, 0, 1))  # exactly symmetric
    for r in range(5):
        a = A[:, :, r]
        rhs = b[:, r] + (a @ x0[:, r] if x0 is not None else 0.0)
        np.testing.assert_allclose(lam[:, :, r], a.T @ a, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(eta[:, r], a.T @ rhs, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("d", [1, 3, 6])
def test_shift_packed_small_and_large_agree_with_the_unpacked_shift(d):
    """``η -= Λ dx`` on packed columns: the einsum path (few columns), the row loop
    (many) and the unpacked matrix product give the same numbers."""
    from gbp_gtsam.solvers.engine.recentre import _SMALL, shift_packed

    rng = np.random.default_rng(d)
    iu, ju, full = tri_index(d)
    n = _SMALL + 3
    G = rng.normal(size=(n, d, d))
    lam = G @ np.swapaxes(G, 1, 2)  # (n, d, d)
    a = np.concatenate([lam[:, iu, ju].T, rng.normal(size=(d, n))])  # (T + d, n)
    dx = rng.normal(size=(d, n))
    want = a[-d:] - np.einsum("nij,jn->in", lam, dx)
    big = a.copy()
    shift_packed(big, dx, full)
    small = a[:, :4].copy()
    shift_packed(small, dx[:, :4], full)
    np.testing.assert_allclose(big[-d:], want, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(small[-d:], want[:, :4], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(small[:-d], a[:-d, :4])  # precisions untouched
