"""Potentials of a group's factors: linearization of kinds and of GTSAM factors.

Contract of :func:`linearize_rows`: for factor rows ``rows`` of a group, at the current
means, it runs the kind's :meth:`~gbp_gtsam.factors.FactorKind.advance` and skip test,
stores the potentials of the factors that send a message (``pot_eta`` and the
precisions, or the rank-1 rows ``vec``), their noise levels and linearization points,
and marks them ``linearized``; a skipped factor's stored potential goes stale unused
(its message is zero). Kinds linearize through the first of their fast paths that
applies (the fused :meth:`~gbp_gtsam.factors.FactorKind.rank1_potentials`, then
:meth:`~gbp_gtsam.factors.FactorKind.linearize_batch_last`), else through
:meth:`~gbp_gtsam.factors.FactorKind.linearize`; GTSAM factors through their own
``linearize()``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from gbp_gtsam import lie
from gbp_gtsam.solvers.engine.layout import BLOCK
from gbp_gtsam.solvers.engine.noise import NOISE_FLOOR
from gbp_gtsam.solvers.engine.options import GBPDivergenceError
from gbp_gtsam.solvers.engine.state import GroupState
from gbp_gtsam.solvers.engine.types import FloatArray, IntArray
from gbp_gtsam.solvers.graph import FactorGroup, key_name

if TYPE_CHECKING:
    from gbp_gtsam.solvers.engine.coordinator import GBPEngine

#: A kind's ``linearize_batch_last``: ``(xs, params, x0) -> (η, Λ, error)``.
BatchLast = Callable[[Sequence[Any], dict[str, Any], FloatArray], tuple[Any, Any, Any]]


def linearize_rows(eng: GBPEngine, gs: GroupState, rows: IntArray) -> None:
    """Linearize factors ``rows`` (sorted) of ``gs`` at the current means (see the module
    docstring)."""
    gs.pair_P = None
    x = eng._slot_means(gs, rows)  # (D, b)
    if gs.g.kind is not None:
        sent = _kind_potentials(eng, gs, rows, x)
        if sent is None:
            return  # every factor skipped: nothing to store
        rows, x = sent
    else:
        _gtsam_potentials(eng, gs, rows, x)
    _check_potentials(eng, gs, rows)
    _store_noise(gs, rows)
    gs.linearized[rows] = True
    gs.lin_mean[:, rows] = x


def _kind_potentials(
    eng: GBPEngine, gs: GroupState, rows: IntArray, x: FloatArray
) -> tuple[IntArray, FloatArray] | None:
    """A kind group's potentials of ``rows`` at stacked means ``x`` ``(D, b)``; returns the
    rows that send a message and their means (None: none does)."""
    g, kind = gs.g, gs.kind
    xs = eng._kind_inputs(gs, rows, x)
    params = {k: v[rows] for k, v in gs.params.items()}
    new = kind.advance(xs, params)
    if new:
        for k, v in new.items():
            gs.params[k][rows] = v
        params = {k: v[rows] for k, v in gs.params.items()}
    if gs.rank1 and kind.has_rank1_potentials:
        # the skip test and the rank-1 potentials from one pass, batch last
        skip, eta, vec = kind.rank1_potentials(xs, params)
        act = ~np.asarray(skip, dtype=bool).reshape(rows.size)
        gs.active[rows] = act
        if not act.all():  # as below: only the factors that send a message
            rows, x = rows[act], x[:, act]
            eta, vec = eta[:, act], vec[:, act]
            if rows.size == 0:
                return None
        gs.pot_eta[:, rows] = eta
        gs.vec[:, rows] = vec
        return rows, x
    skipped = kind.skip(xs, params)
    if skipped is not None:
        act = ~np.asarray(skipped, dtype=bool).reshape(rows.size)
        gs.active[rows] = act
        if not act.all():  # linearize only the factors that send a message
            # (a skipped factor's stored potential goes stale unused: its message is zero)
            rows, x = rows[act], x[:, act]
            xs = [xi[act] for xi in xs]
            params = {k: v[act] for k, v in params.items()}
            if rows.size == 0:
                return None
    else:
        gs.active[rows] = True
    if not gs.rank1 and kind.has_linearize_batch_last:
        # batch-last potentials, nothing to transpose
        eta, lam = fast_potentials(kind.linearize_batch_last, xs, params, x)
        if rows.size == g.size and gs._lam is not None:
            gs._lam, gs.pot_eta = lam, eta  # (rows are all rows, in order)
        else:
            gs.full_potentials()[:, :, rows] = lam
            gs.pot_eta[:, rows] = eta
        return rows, x
    if all(sp == lie.VECTOR for sp in kind.spaces):
        lin = kind.linearize(xs, params)
    else:  # potentials in the chart at the origins: x0 = tangent means
        lin = kind.linearize(xs, params, x0=x.T)
    gs.pot_eta[:, rows] = lin.eta.T
    if gs.rank1 and lin.row is not None:
        # scalar residual: the potential is v vᵀ, v the whitened Jacobian row
        gs.vec[:, rows] = np.ascontiguousarray(lin.row.T)  # (D, b)
    else:
        gs.full_potentials()[:, :, rows] = np.moveaxis(lin.lam, 0, -1)
    return rows, x


def _gtsam_potentials(eng: GBPEngine, gs: GroupState, rows: IntArray, x: FloatArray) -> None:
    """A group of GTSAM factors: each factor's own ``linearize()``, one by one."""
    g = gs.g
    assert g.factors is not None and g.source is not None
    vals = eng._gtsam_values()
    for j, r in enumerate(rows):
        f = g.factors[r]
        jf = f.linearize(vals)
        A, b = jf.jacobian()
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
            names = ", ".join(key_name(eng.vars.keys[v]) for v in g.var[r])
            raise ValueError(
                f"factor {g.source[r]} ({g.label} on {names}) linearized to a "
                "non-finite Jacobian or error"
            )
        lam = A.T @ A
        gs.full_potentials()[:, :, r] = lam
        gs.pot_eta[:, r] = A.T @ b + lam @ x[:, j]
        gs.active[r] = True


def _check_potentials(eng: GBPEngine, gs: GroupState, rows: IntArray) -> None:
    """Raise :class:`GBPDivergenceError` if a stored potential of ``rows`` is not finite."""
    # (rows come sorted from flatnonzero: all of them are a slice, no gather)
    sel = slice(None) if rows.size == gs.g.size else rows
    if gs.rank1:
        finite = np.isfinite(gs.vec[:, rows]).all(axis=0)
    else:
        finite = np.isfinite(gs.pot_lam[:, :, sel]).all(axis=(0, 1))
    finite &= np.isfinite(gs.pot_eta[:, sel]).all(axis=0)
    if not finite.all():
        raise nonfinite_potential(eng, gs.g, int(rows[np.flatnonzero(~finite)[0]]))


def _store_noise(gs: GroupState, rows: IntArray) -> None:
    """Per slot, the noise levels of ``rows`` from their stored potentials."""
    sel = slice(None) if rows.size == gs.g.size else rows
    v = gs.vec[:, rows] if gs.rank1 else None
    for s, ix in enumerate(gs.slot_idx):
        sl = slice(int(ix[0]), int(ix[-1]) + 1)
        if v is not None:  # max |v_i v_j| over the slot's block is its largest v_i²
            vs = np.abs(v[sl]).max(axis=0)
            gs.noise[s][rows] = NOISE_FLOOR * (vs * vs)
        else:
            gs.noise[s][rows] = NOISE_FLOOR * np.abs(gs.lam[sl, sl][:, :, sel]).max(axis=(0, 1))


def fast_potentials(
    fast: BatchLast, xs: Sequence[Any], params: dict[str, Any], x: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """A kind's ``linearize_batch_last`` over blocks of at most ``BLOCK`` rows (its
    temporaries then stay in cache: ~2x faster than one call on 64k rows)."""
    n = x.shape[1]
    if n <= BLOCK:
        eta, lam, _ = fast(xs, params, x)
        return eta, lam
    D = x.shape[0]
    size = -(-n // -(-n // BLOCK))
    eta, lam = np.empty((D, n)), np.empty((D, D, n))
    for start in range(0, n, size):
        sl = slice(start, min(n, start + size))
        block = {k: v[sl] for k, v in params.items()}
        e_b, l_b, _ = fast([xi[sl] for xi in xs], block, x[:, sl])
        eta[:, sl], lam[:, :, sl] = e_b, l_b
    return eta, lam


def nonfinite_potential(eng: GBPEngine, g: FactorGroup, r: int) -> GBPDivergenceError:
    """The error for factor ``r`` of ``g`` whose potential came out non-finite."""
    keys = tuple(int(eng.vars.keys[v]) for v in g.var[r])
    names = ", ".join(key_name(k) for k in keys)
    return GBPDivergenceError(
        f"{g.label} factor on {names} linearized to a non-finite potential at "
        f"iteration {eng.iteration} (the estimate of {names} diverged)",
        keys=keys,
    )
