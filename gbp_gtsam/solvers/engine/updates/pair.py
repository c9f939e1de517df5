"""Update path: binary groups whose two slots share a class (both ways at once).

Contract of :func:`pair_messages`: the messages of a binary group's rows to both
slots, in one kernel call: the slot-0 problem is the slot-1 problem with the slots
swapped, so the two are stacked along the batch axis and
:func:`~gbp_gtsam.gaussian.schur_rows` runs once (the same arithmetic per column as
two calls of :func:`~gbp_gtsam.solvers.engine.updates.generic.binary_message`).

Contract of :func:`step` (the *linear pair* step, when :func:`applies`): a linearized
linear binary group updating as a whole, undamped, nothing held stale, every factor
sending both ways (e.g. a planner's dynamics chain) receives both slots' messages in
one gather and sends both in one :func:`pair_messages` call: the numbers of the
generic update, in fewer passes over memory.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gbp_gtsam.gaussian import schur_rows
from gbp_gtsam.solvers.engine.layout import block_view
from gbp_gtsam.solvers.engine.noise import clean
from gbp_gtsam.solvers.engine.state import GroupState
from gbp_gtsam.solvers.engine.types import BoolArray, FloatArray, Incoming, RefreshMap, Rows

if TYPE_CHECKING:
    from gbp_gtsam.solvers.engine.coordinator import GBPEngine


def applies(gs: GroupState, upd: BoolArray, refresh: RefreshMap) -> bool:
    """Whether ``gs`` updates by :func:`step`: a linearized linear binary group (slots of
    one class, laid out side by side) updating as a whole (``upd`` all True), every
    factor sending both ways, nothing held stale, undamped."""
    g = gs.g
    return (
        len(g.dims) == 2
        and g.linear
        and not gs.rank1  # (dense potentials)
        and gs.cls[0] == gs.cls[1]
        and gs.off[1] == gs.off[0] + g.size
        and all(gs.echo_self)
        and gs.damping == 0.0
        and (refresh is None or gs.cls[0] not in refresh)
        and np.count_nonzero(upd) == upd.size  # (C calls: cheaper than ndarray.all here)
        and np.count_nonzero(gs.linearized) == gs.linearized.size
        and np.count_nonzero(gs.active) == gs.active.size
        and np.count_nonzero(gs.send) == gs.send.size
    )


def step(eng: GBPEngine, gs: GroupState) -> None:
    """The update of an :func:`applies` group: both slots receive in one gather (their
    messages are adjacent), both send in one :func:`pair_messages` call."""
    cl = eng.classes[gs.cls[0]]
    B = gs.g.size
    both = slice(gs.off[0], gs.off[0] + 2 * B)  # slot 0's messages, then slot 1's
    b0, b1 = gs.blocks
    x = cl.inc[:, both]  # the incoming messages are formed where they are kept
    if b0 is not None and b1 is not None:
        R = cl.bel.shape[0]
        for s, blk in ((0, b0), (1, b1)):  # regular blocks of variables (chains): strided
            n1, n2 = blk[1:3]
            dst = x[:, s * B : (s + 1) * B].view()
            dst.shape = (R, n1, n2)  # (a view: splits the contiguous batch axis)
            dst[...] = block_view(cl.bel, blk)
        x -= cl.msg[:, both]
    else:
        np.subtract(np.take(cl.bel, cl.target[both], axis=1), cl.msg[:, both], out=x)
    T = cl.T
    inc = [(x[:T, :B], x[T:, :B]), (x[:T, B:], x[T:, B:])]
    (l0, e0), (l1, e1) = pair_messages(eng, gs, slice(0, B), gs.lam, gs.pot_eta, inc)
    cl.msg_lam[:, both.start : both.start + B] = l0
    cl.msg_eta[:, both.start : both.start + B] = e0
    cl.msg_lam[:, both.start + B : both.stop] = l1
    cl.msg_eta[:, both.start + B : both.stop] = e1
    gs.sent[:] = True


def pair_messages(
    eng: GBPEngine,
    gs: GroupState,
    sel: Rows,
    P: FloatArray,
    q: FloatArray,
    inc: list[Incoming],
) -> list[tuple[FloatArray, FloatArray]]:
    """Both slots' messages of rows ``sel`` of a binary group (slots of one class and
    dimension), noise-cleaned: ``[(Λ_0 (T, b), η_0 (d, b)), (Λ_1, η_1)]``.

    ``P`` ``(D, D, b)``, ``q`` ``(D, b)``: the rows' potentials; ``inc``: per slot its
    incoming messages. The stacked problem has ``2b`` columns: slot 1's messages, then
    slot 0's; its incoming messages are then slot 0's, then slot 1's: for the whole
    group that is one slice of the class array. For a linear group the
    swapped-and-stacked potentials and noise levels are kept (``gs.pair_P``).
    """
    d = gs.g.dims[0]
    n = q.shape[1]
    cl = eng.classes[gs.cls[0]]
    whole = isinstance(sel, slice) and sel.start == 0 and sel.stop == gs.g.size
    cached = gs.pair_P if whole else None
    if cached is None:
        perm = np.r_[d : 2 * d, 0:d]
        P2 = np.concatenate([P[perm][:, perm], P], axis=2)
        q2 = np.concatenate([q[perm], q], axis=1)
        noise2 = np.concatenate([gs.noise[1][sel], gs.noise[0][sel]])
        if whole and gs.g.linear:
            gs.pair_P = (P2, q2, noise2)
    else:
        P2, q2, noise2 = cached
    B = gs.g.size
    if whole and gs.off[1] == gs.off[0] + B:
        both = cl.inc[:, gs.off[0] : gs.off[0] + 2 * B]  # slot 0's, then slot 1's
        T = cl.T
        C2, c2 = both[:T], both[T:]
    else:
        C2 = np.concatenate([inc[0][0], inc[1][0]], axis=1)
        c2 = np.concatenate([inc[0][1], inc[1][1]], axis=1)
    lam2, eta2 = schur_rows(P2, q2, 0, d, d, d, C2, c2, eng.opt.pivot_tolerance)
    eta2 = clean(lam2, eta2, noise2, cl.full)
    return [(lam2[:, n:], eta2[:, n:]), (lam2[:, :n], eta2[:, :n])]
