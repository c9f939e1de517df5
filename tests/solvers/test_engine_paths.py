"""Each of the engine's update paths against dense Gaussian algebra or the generic path.

Kernel tests: a path's messages on small random batches (seeded) equal the closed-form
Schur complement ``Λ = P_ss − P_sr (P_rr + C)⁻¹ P_rs``, ``η = q_s − P_sr (P_rr + C)⁻¹
(q_r + c)``. Engine tests: a graph solved with a path on gives the numbers of the
same graph with the path switched off (the generic update).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from gbp_graphs import RangeKind, loopy_grid, range_graph

from gbp_gtsam.gaussian import tri_index
from gbp_gtsam.solvers import EngineOptions, GBPEngine, analyse
from gbp_gtsam.solvers.engine.updates import fused_rank1, generic, pair, rank1, support

TOL = 1e-12  # pivot tolerance of the kernels


def _pd(rng, n, b, rank=None):
    """``(n, n, b)`` symmetric positive (semi-)definite matrices."""
    A = rng.normal(size=(b, n, rank or n))
    M = A @ np.swapaxes(A, 1, 2)
    if rank is None:
        M += 0.1 * np.eye(n)
    return np.moveaxis(M, 0, -1)


def _dense(P, q, s, d, C, c):
    """The closed-form message to slot ``s`` of binary factors with slots of dimension ``d``:
    full ``(d, d, b)`` precision and ``(d, b)`` information."""
    Is = slice(s * d, (s + 1) * d)
    Ir = slice((1 - s) * d, (2 - s) * d)
    Pb, qb = np.moveaxis(P, -1, 0), q.T
    Cb, cb = np.moveaxis(C, -1, 0), c.T
    M = Pb[:, Ir, Ir] + Cb
    K = Pb[:, Is, Ir] @ np.linalg.inv(M)
    lam = Pb[:, Is, Is] - K @ Pb[:, Ir, Is]
    eta = qb[:, Is] - np.einsum("bij,bj->bi", K, qb[:, Ir] + cb)
    return np.moveaxis(lam, 0, -1), eta.T


def _batch(rng, d=3, b=40, rank=None):
    P = _pd(rng, 2 * d, b, rank)
    q = rng.normal(size=(2 * d, b))
    C = _pd(rng, d, b)
    c = rng.normal(size=(d, b))
    return P, q, C, c


def _packed(full_lam, iu, ju):
    return full_lam[iu, ju]


@pytest.mark.parametrize("s", [0, 1])
def test_generic_binary_message_is_the_schur_complement(s):
    rng = np.random.default_rng(10 + s)
    d = 3
    P, q, C, c = _batch(rng, d)
    iu, ju, full = tri_index(d)
    lam, eta = generic.binary_message(
        P, q, s, (0, d), (d, d), (C[iu, ju], c), np.zeros(P.shape[-1]), full, TOL
    )
    ref_lam, ref_eta = _dense(P, q, s, d, C, c)
    np.testing.assert_allclose(lam, _packed(ref_lam, iu, ju), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(eta, ref_eta, rtol=1e-10, atol=1e-12)


def test_generic_joint_messages_of_a_ternary_factor():
    """An n-ary factor's message to each slot: marginal of potential plus the other slots'
    incoming messages (the joint minus the slot's own incoming message)."""
    rng = np.random.default_rng(4)
    d, a, b = 2, 3, 25
    D = d * a
    P = _pd(rng, D, b)
    q = rng.normal(size=(D, b))
    iu, ju, full = tri_index(d)
    inc_full = [_pd(rng, d, b) for _ in range(a)]
    inc_eta = [rng.normal(size=(d, b)) for _ in range(a)]
    cls = [_Cls(d)] * a
    slots = [slice(t * d, (t + 1) * d) for t in range(a)]
    joint = generic.JointMessages(
        P, q, cls, slots, [(m[iu, ju], e) for m, e in zip(inc_full, inc_eta, strict=True)]
    )
    for s in range(a):
        lam, eta = joint.message(s, np.arange(s * d, (s + 1) * d), np.zeros(b), TOL)
        # reference: add every other slot's incoming message, marginalise onto slot s
        Pb, qb = np.moveaxis(P, -1, 0).copy(), q.T.copy()
        for t in range(a):
            if t != s:
                Pb[:, slots[t], slots[t]] += np.moveaxis(inc_full[t], -1, 0)
                qb[:, slots[t]] += inc_eta[t].T
        keep = np.arange(s * d, (s + 1) * d)
        rest = np.setdiff1d(np.arange(D), keep)
        K = Pb[:, keep][:, :, rest] @ np.linalg.inv(Pb[:, rest][:, :, rest])
        ref_lam = Pb[:, keep][:, :, keep] - K @ Pb[:, rest][:, :, keep]
        ref_eta = qb[:, keep] - np.einsum("bij,bj->bi", K, qb[:, rest])
        np.testing.assert_allclose(lam, np.moveaxis(ref_lam, 0, -1)[iu, ju], rtol=1e-9)
        np.testing.assert_allclose(eta, ref_eta.T, rtol=1e-9, atol=1e-12)


@dataclasses.dataclass
class _Cls:
    """The parts of a variable class the joint messages read (packed index, unpack)."""

    d: int

    def __post_init__(self):
        self.iu, self.ju, self.full = tri_index(self.d)

    def unpack(self, lam):
        return lam[self.full]


@pytest.mark.parametrize("s", [0, 1])
def test_rank1_message_equals_the_dense_schur_complement_of_v_vt(s):
    rng = np.random.default_rng(20 + s)
    d, b = 4, 50
    v = rng.normal(size=(2 * d, b))
    P = v[:, None, :] * v[None, :, :]
    q = rng.normal(size=(2 * d, b))
    C, c = _pd(rng, d, b), rng.normal(size=(d, b))
    iu, ju, full = tri_index(d)
    inc = (C[iu, ju], c)
    lam, eta = rank1.rank1_message(q, v, s, (0, d), (d, d), inc, np.zeros(b), full, TOL)
    ref_lam, ref_eta = _dense(P, q, s, d, C, c)
    np.testing.assert_allclose(lam, ref_lam[iu, ju], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(eta, ref_eta, rtol=1e-9, atol=1e-12)
    # and the generic kernel on the formed v vᵀ
    lam_g, eta_g = generic.binary_message(P, q, s, (0, d), (d, d), inc, np.zeros(b), full, TOL)
    np.testing.assert_allclose(lam, lam_g, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(eta, eta_g, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("s", [0, 1])
def test_support_message_equals_the_full_rank1_kernel(s):
    """Rows that vanish on velocities (an inter-robot factor): the support kernel's
    message is the full rank-1 kernel's, exactly zero off the support."""
    rng = np.random.default_rng(30 + s)
    d, b = 4, 60
    v = rng.normal(size=(2 * d, b))
    v[[2, 3, 6, 7]] = 0.0  # positions only
    q = rng.normal(size=(2 * d, b))
    q[[2, 3, 6, 7]] = 0.0
    C, c = _pd(rng, d, b), rng.normal(size=(d, b))
    iu, ju, full = tri_index(d)
    inc = (C[iu, ju], c)
    sups = support.supports(v, [np.arange(0, d), np.arange(d, 2 * d)])
    assert [x.tolist() for x in sups] == [[0, 1], [0, 1]]
    noise = support.slot_noise(v, s * d, sups[s])
    np.testing.assert_allclose(noise, 1e-12 * np.abs(v[s * d : s * d + 2]).max(axis=0) ** 2)
    lam, eta = support.support_message(q.copy(), v, s, (0, d), (d, d), inc, sups, noise, full, TOL)
    lam_f, eta_f = rank1.rank1_message(q.copy(), v, s, (0, d), (d, d), inc, noise, full, TOL)
    np.testing.assert_allclose(lam, lam_f, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(eta, eta_f, rtol=1e-9, atol=1e-12)
    off = [k for k in range(iu.size) if iu[k] >= 2 or ju[k] >= 2]
    assert not lam[off].any() and not eta[2:].any()
    ref_lam, ref_eta = _dense(v[:, None] * v[None], q, s, d, C, c)
    np.testing.assert_allclose(lam, ref_lam[iu, ju], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(eta[:2], ref_eta[:2], rtol=1e-9, atol=1e-12)


def _grid_engine(**opts):
    variables, groups = analyse(*loopy_grid(4, 5, d=2, rng=np.random.default_rng(6)))
    return GBPEngine(variables, groups, EngineOptions(**opts))


def _chain_engine():
    variables, groups = analyse(*loopy_grid(1, 7, d=2, rng=np.random.default_rng(6)))
    return GBPEngine(variables, groups, EngineOptions())


def test_pair_messages_equal_two_binary_messages():
    """Both slots in one stacked kernel call give each slot's own Schur complement."""
    eng = _grid_engine()
    gi = next(i for i, gs in enumerate(eng.groups) if len(gs.g.dims) == 2)
    gs = eng.groups[gi]
    rng = np.random.default_rng(7)
    d, b = 2, 9
    P, q = _pd(rng, 2 * d, b), rng.normal(size=(2 * d, b))
    iu, ju, full = tri_index(d)
    Cs = [_pd(rng, d, b) for _ in range(2)]
    cs = [rng.normal(size=(d, b)) for _ in range(2)]
    inc = [(C[iu, ju], c) for C, c in zip(Cs, cs, strict=True)]
    rows = np.arange(b)  # (not the whole group: nothing cached)
    out = pair.pair_messages(eng, gs, rows, P, q, inc)
    assert gs.pair_P is None
    for s in (0, 1):
        noise = gs.noise[s][rows]
        ref = generic.binary_message(P, q, s, (0, d), (d, d), inc[1 - s], noise, full, TOL)
        np.testing.assert_array_equal(out[s][0], ref[0])
        np.testing.assert_array_equal(out[s][1], ref[1])
        dense_lam, dense_eta = _dense(P, q, s, d, Cs[1 - s], cs[1 - s])
        np.testing.assert_allclose(out[s][0], dense_lam[iu, ju], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(out[s][1], dense_eta, rtol=1e-9, atol=1e-12)


def _messages(eng):
    return [cl.msg.copy() for cl in eng.classes]


def test_linear_pair_step_equals_the_generic_update(monkeypatch):
    calls = []
    orig = pair.step
    monkeypatch.setattr(pair, "step", lambda eng, gs: (calls.append(1), orig(eng, gs)))
    fast = _grid_engine()
    for _ in range(6):
        fast.iterate()
    assert calls  # the pair step ran
    monkeypatch.setattr(pair, "applies", lambda gs, upd, refresh: False)
    slow = _grid_engine()
    for _ in range(6):
        slow.iterate()
    for a, b in zip(_messages(fast), _messages(slow), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())


@dataclasses.dataclass(frozen=True)
class FusedRange(RangeKind):
    """The test range kind with a hand-written fused rank-1 path (closed form: ``v = J/σ``
    with ``J = [-u, u]``, ``η = λ Jᵀ (J x − e)``)."""

    def rank1_potentials(self, xs, params):
        diff = xs[1] - xs[0]
        dist = np.linalg.norm(diff, axis=1)
        u = diff / dist[:, None]
        e = dist - params["r"]
        J = np.concatenate([-u, u], axis=1)  # (B, 4)
        x = np.concatenate([xs[0], xs[1]], axis=1)
        lam_i = 1.0 / self.sigma**2
        rhs = np.einsum("bi,bi->b", J, x) - e
        eta = (J * (lam_i * rhs)[:, None]).T
        return np.zeros(dist.size, bool), eta, (J * np.sqrt(lam_i)).T


def test_fused_kind_declares_its_fast_path_and_matches_the_default():
    fused, plain = FusedRange(sigma=0.05), RangeKind(sigma=0.05)
    assert fused.has_rank1_potentials and not plain.has_rank1_potentials
    rng = np.random.default_rng(8)
    xs = [rng.normal(size=(12, 2)), rng.normal(size=(12, 2)) + 3.0]
    params = {"r": rng.uniform(1, 4, size=12)}
    a, b = fused.rank1_potentials(xs, params), plain.rank1_potentials(xs, params)
    assert np.array_equal(a[0], b[0])
    np.testing.assert_allclose(a[1], b[1], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(a[2], b[2], rtol=1e-12, atol=1e-12)


def _range_engine(**opts):
    variables, groups = analyse(*range_graph())
    groups = [
        dataclasses.replace(g, kind=FusedRange(sigma=g.kind.sigma))
        if isinstance(g.kind, RangeKind)
        else g
        for g in groups
    ]
    return GBPEngine(variables, groups, EngineOptions(**opts))


@pytest.mark.parametrize("damping", [0.0, 0.4])
def test_fused_rank1_step_equals_the_generic_rank1_update(monkeypatch, damping):
    """Relinearize, receive and send in one pass gives the generic update's numbers (the
    generic path then stores ``v`` and sends through the rank-1 kernel)."""
    calls = []
    orig = fused_rank1.step
    monkeypatch.setattr(fused_rank1, "step", lambda *a, **k: (calls.append(1), orig(*a, **k))[1])
    fast = _range_engine(damping=damping)
    for _ in range(15):
        fast.iterate()
    assert calls
    monkeypatch.setattr(fused_rank1, "applies", lambda eng, gs, r: False)
    slow = _range_engine(damping=damping)
    assert any(gs.rank1 for gs in slow.groups)
    for _ in range(15):
        slow.iterate()
    for i in range(len(fast.vars.dims)):
        a, b = fast.mean_of(i), slow.mean_of(i)
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize("strided", [True, False])
def test_linear_pair_step_receives_beliefs_less_own_messages(monkeypatch, strided):
    """The pair step forms each slot's incoming message ``belief − own message`` in the
    class array (a chain: regular blocks of variables, read as strided views; with the
    blocks dropped: one gather), exactly, and both ways give the same messages."""
    seen = []
    orig = pair.step

    def step(eng, gs):
        if not strided:
            gs.blocks = [None, None]
        cl = eng.classes[gs.cls[0]]
        B = gs.g.size
        both = slice(gs.off[0], gs.off[0] + 2 * B)
        want = np.take(cl.bel, cl.target[both], axis=1) - cl.msg[:, both]
        seen.append(all(b is not None for b in gs.blocks))
        orig(eng, gs)
        np.testing.assert_array_equal(cl.inc[:, both], want)

    monkeypatch.setattr(pair, "step", step)
    eng = _chain_engine()
    for _ in range(4):
        eng.iterate()
    assert seen and all(seen) == strided  # a chain's slots are regular blocks
    monkeypatch.setattr(pair, "step", orig)
    ref = _chain_engine()
    for _ in range(4):
        ref.iterate()
    for a, b in zip(_messages(eng), _messages(ref), strict=True):
        np.testing.assert_array_equal(a, b)
