"""Update path: the generic message update (any arity, dense potentials).

Contract of :func:`update_messages`: for the ``rows`` of a group (linearized, their
incoming messages already received into the classes' ``inc`` arrays), recompute every
outgoing message: per slot the Schur complement of potential plus the incoming
messages of the *other* slots, onto the slot (:func:`binary_message`, the n-ary
:class:`JointMessages`, a unary factor's potential itself), noise-cleaned, then
:func:`commit` (damping, skipped factors). Binary groups kept as rank 1 send through
:func:`~gbp_gtsam.solvers.engine.updates.rank1.rank1_message`, binary groups whose
slots share a class through
:func:`~gbp_gtsam.solvers.engine.updates.pair.pair_messages`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from gbp_gtsam.gaussian import schur_message, schur_rows
from gbp_gtsam.solvers.engine.layout import BLOCK
from gbp_gtsam.solvers.engine.noise import clean
from gbp_gtsam.solvers.engine.state import GroupState, VariableClass, decays
from gbp_gtsam.solvers.engine.types import BoolArray, FloatArray, Incoming, IntArray, Rows
from gbp_gtsam.solvers.engine.updates import pair, rank1

if TYPE_CHECKING:
    from gbp_gtsam.solvers.engine.coordinator import GBPEngine


def update_messages(eng: GBPEngine, gs: GroupState, rows: IntArray | None) -> None:
    """Recompute the outgoing messages of ``rows`` (None: all), in cache-sized blocks."""
    n = gs.g.size if rows is None else rows.size
    size = -(-n // -(-n // BLOCK))  # equal blocks of at most BLOCK
    for start in range(0, n, size):
        stop = min(n, start + size)
        messages_block(eng, gs, slice(start, stop) if rows is None else rows[start:stop])


def binary_message(
    P: FloatArray,
    q: FloatArray,
    s: int,
    starts: Sequence[int],
    dims: Sequence[int],
    inc_r: Incoming,
    noise: FloatArray,
    full: IntArray,
    tol: float,
) -> tuple[FloatArray, FloatArray]:
    """Packed message ``(T, b)`` and information ``(d_s, b)`` to slot ``s`` of ``b``
    binary factors with dense potentials ``P`` ``(D, D, b)``, ``q`` ``(D, b)``, given the
    other slot's incoming message ``inc_r`` (see
    :func:`~gbp_gtsam.solvers.engine.updates.rank1.rank1_message` for the arguments)."""
    r = 1 - s
    lam, eta = schur_rows(P, q, starts[s], dims[s], starts[r], dims[r], inc_r[0], inc_r[1], tol)
    return lam, clean(lam, eta, noise, full)


class JointMessages:
    """Messages of ``a``-ary factors (``a > 2``) from their joint: potential plus every
    incoming message, each slot's own taken out for its message and put back after (in
    slot order: the numbers depend on it, to rounding)."""

    def __init__(
        self,
        P: FloatArray,
        q: FloatArray,
        cls: Sequence[VariableClass],
        slots: Sequence[slice],
        inc: Sequence[Incoming],
    ) -> None:
        self.lam, self.eta = P.copy(), q.copy()
        self.cls, self.slots, self.inc = cls, slots, inc
        for t in range(len(slots)):
            self.lam[slots[t], slots[t]] += cls[t].unpack(inc[t][0])
            self.eta[slots[t]] += inc[t][1]

    def message(
        self, s: int, idx: IntArray, noise: FloatArray, tol: float
    ) -> tuple[FloatArray, FloatArray]:
        """Packed message ``(T, b)`` and information ``(d_s, b)`` to slot ``s`` (its
        coordinates ``idx`` in the stacked factor)."""
        cl, Ls, inc_s = self.cls[s], self.slots[s], self.inc[s]
        # the slot's own incoming message is excluded from its outgoing one
        own = cl.unpack(inc_s[0])
        self.lam[Ls, Ls] -= own
        self.eta[Ls] -= inc_s[1]
        new_lam, new_eta = schur_message(self.lam, self.eta, idx, tol)
        new_lam = new_lam[cl.iu, cl.ju]
        new_eta = clean(new_lam, new_eta, noise, cl.full)
        self.lam[Ls, Ls] += own
        self.eta[Ls] += inc_s[1]
        return new_lam, new_eta


def messages_block(eng: GBPEngine, gs: GroupState, sel: Rows) -> None:
    """The messages of rows ``sel`` of ``gs`` (one cache-sized block)."""
    g = gs.g
    a = len(g.dims)
    tol = eng.opt.pivot_tolerance
    P = None if gs.rank1 else gs.lam[:, :, sel]
    q = gs.pot_eta[:, sel]
    if isinstance(sel, slice):
        msel: list[IntArray | slice] = [slice(off + sel.start, off + sel.stop) for off in gs.off]
    else:
        msel = [off + sel for off in gs.off]
    cls = [eng.classes[c] for c in gs.cls]
    inc: list[Incoming] = []
    for cl, m in zip(cls, msel, strict=True):
        x = cl.inc[:, m] if isinstance(m, slice) else np.take(cl.inc, m, axis=1)
        inc.append((x[: cl.T], x[cl.T :]))
    active = gs.active[sel]
    send = gs.send[sel]
    starts = [int(ix[0]) for ix in gs.slot_idx]
    slots = [slice(int(ix[0]), int(ix[-1]) + 1) for ix in gs.slot_idx]
    joint: JointMessages | None = None
    pre = None
    if (
        a == 2
        and P is not None
        and gs.cls[0] == gs.cls[1]
        and g.dims[0] == g.dims[1]
        and send.any(axis=0).all()
    ):
        pre = pair.pair_messages(eng, gs, sel, P, q, inc)
    for s in range(a):
        send_s = send[:, s]
        if not send_s.any():
            continue
        cl = cls[s]
        noise = gs.noise[s][sel]
        if pre is not None:
            new_lam, new_eta = pre[s]
        elif a == 1:
            assert P is not None  # (a unary group is never rank 1)
            new_lam, new_eta = P[cl.iu, cl.ju], q
        elif a == 2 and P is None:
            new_lam, new_eta = rank1.rank1_message(
                q, gs.vec[:, sel], s, starts, g.dims, inc[1 - s], noise, cl.full, tol
            )
        elif a == 2:
            assert P is not None
            new_lam, new_eta = binary_message(
                P, q, s, starts, g.dims, inc[1 - s], noise, cl.full, tol
            )
        else:
            if joint is None:
                assert P is not None
                joint = JointMessages(P, q, cls, slots, inc)
            new_lam, new_eta = joint.message(s, gs.slot_idx[s], noise, tol)
        commit(gs, cl, msel[s], sel, new_lam, new_eta, active, send_s)


def commit(
    gs: GroupState,
    cl: VariableClass,
    m: IntArray | slice,
    sel: Rows,
    new_lam: FloatArray,
    new_eta: FloatArray,
    active: BoolArray,
    send_s: BoolArray,
) -> None:
    """Store computed messages ``(new_lam, new_eta)`` of rows ``sel`` at columns ``m`` of
    ``cl``: damped (``(1 − α)·new + α·old``), and zero where the factor is skipped or
    does not send (a silenced damped message decays, see
    :func:`~gbp_gtsam.solvers.engine.state.decays`)."""
    ok = active & send_s
    if gs.damping > 0.0:
        damp = gs.damping
        old_lam, old_eta = cl.msg_lam[:, m], cl.msg_eta[:, m]
        new_lam = (1.0 - damp) * new_lam + damp * old_lam
        new_eta = (1.0 - damp) * new_eta + damp * old_eta
        if not ok.all():  # a silenced factor's message decays (see decays)
            dec = ~active & send_s & (gs.silent[sel] + 1 < decays(damp))
            new_lam = np.where(ok, new_lam, np.where(dec, damp * old_lam, 0.0))
            new_eta = np.where(ok, new_eta, np.where(dec, damp * old_eta, 0.0))
    elif not ok.all():  # undamped, a skipped factor sends nothing at once
        new_lam = np.where(ok, new_lam, 0.0)
        new_eta = np.where(ok, new_eta, 0.0)
    cl.msg_lam[:, m] = new_lam
    cl.msg_eta[:, m] = new_eta
