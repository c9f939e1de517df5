"""Update path: fused rank-1 (relinearize, receive and send in one pass).

Applies (:func:`applies`) to a nonlinear binary kind with a scalar residual on vector
slots that overrides :meth:`~gbp_gtsam.factors.FactorKind.rank1_potentials`, when it
is relinearized at every update (policy ``"always"``, or a caller forcing it).

Contract of :func:`step`: the numbers of the generic update of the same rows
(advance the kind's state, relinearize, receive, send by Sherman–Morrison through the
:mod:`~gbp_gtsam.solvers.engine.updates.support` kernel, skipped factors send zero or
decay), with the potentials fed to the messages directly: under ``"always"`` they are
not stored (nothing reads them again). Returns whether any message changed and, when
every factor holding a message updated, the group's messages summed per variable per
class (else None: summed when needed).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from gbp_gtsam import lie
from gbp_gtsam.solvers.engine.layout import scatter_sum
from gbp_gtsam.solvers.engine.linearize import nonfinite_potential
from gbp_gtsam.solvers.engine.receive import refresh_incoming
from gbp_gtsam.solvers.engine.state import GroupState, decays, mark_sent
from gbp_gtsam.solvers.engine.types import (
    BoolArray,
    FloatArray,
    Incoming,
    IntArray,
    RefreshMap,
)
from gbp_gtsam.solvers.engine.updates import support as sup

if TYPE_CHECKING:
    from gbp_gtsam.solvers.engine.coordinator import GBPEngine

#: Per class index, a group's messages summed per variable ``(T + d, V_c)``.
Sums = dict[int, FloatArray]


def applies(eng: GBPEngine, gs: GroupState, relinearize_all: bool) -> bool:
    """Whether ``gs`` updates by :func:`step` (see the module docstring)."""
    return (
        gs.rank1
        and gs.kind.has_rank1_potentials
        and all(sp == lie.VECTOR for sp in gs.kind.spaces)
        and not gs.g.linear
        and (eng.opt.relinearize == "always" or relinearize_all)
    )


@dataclass
class _Sending:
    """The rows of a fused update that send (active), and where their inputs are."""

    rows: IntArray  # (n,) group rows of the active factors
    loc: IntArray | None  # their positions among the updating rows (None: all of them)
    pos: IntArray | None  # their positions among the received rows (None: the same)
    eta: FloatArray  # (D, n) their potentials' information vectors
    vec: FloatArray  # (D, n) their whitened rows
    x: list[FloatArray]  # per slot their means (n_upd, d_s) (all updating rows)


def step(
    eng: GBPEngine,
    gs: GroupState,
    upd: BoolArray,
    refresh: RefreshMap,
    receive_all: bool,
    keep_incoming: bool = True,
) -> tuple[bool, Sums | None]:
    """The update of the ``upd`` rows of an :func:`applies` group (see the module
    docstring; ``receive_all``, ``keep_incoming`` as in
    :meth:`~gbp_gtsam.solvers.engine.GBPEngine.iterate`)."""
    # every factor that holds a message updates: the group's sums are those of the
    # new messages alone
    # (flags counted with np.count_nonzero: a C call, where ndarray.any/all cost more than
    # the arithmetic of a pass over a few hundred rows)
    covers = np.count_nonzero(gs.sent > upd) == 0  # (sent and not updating)
    fresh: Sums | None = {} if covers else None
    rows = np.flatnonzero(upd)
    xs, act, eta, vec = _potentials(eng, gs, rows)
    gs.active[rows] = act
    inc: dict[int, Incoming] = {}
    if receive_all:
        inc = refresh_incoming(eng, gs, rows, refresh, keep_incoming)
    every = np.count_nonzero(act) == act.size
    work = act if every else act | gs.sent[rows]  # rows that compute (or clear)
    n_work = work.size if every else np.count_nonzero(work)
    all_work = n_work == work.size
    if not (all_work or n_work):
        return False, None
    pos = None  # position of each row in the refreshed rows (None: the same)
    if not receive_all:
        if all_work:
            inc = refresh_incoming(eng, gs, rows, refresh, keep_incoming)
        else:
            sub = np.flatnonzero(work)
            inc = refresh_incoming(eng, gs, rows[sub], refresh, keep_incoming)
            pos = np.cumsum(work) - 1
    if every:
        sending = _Sending(rows, None, pos, eta, vec, xs)
        clear = rows[:0]
    else:
        a_loc = np.flatnonzero(act)
        sending = _Sending(rows[a_loc], a_loc, pos, eta[:, a_loc], vec[:, a_loc], xs)
        clear = rows[work & ~act]  # skipped factors that still hold a message
    if sending.rows.size:
        _send(eng, gs, sending, inc, fresh)
    if clear.size:
        fresh = _clear_silenced(eng, gs, clear, fresh)
    if all_work:
        mark_sent(gs, rows, act)
    else:
        mark_sent(gs, rows[work], act[work])
    if fresh is not None:
        V = {c: eng.classes[c].var.size for c in gs.cls}
        fresh = {c: fresh.get(c, np.zeros((0, V[c]))) for c in gs.cls}
    return True, fresh


def _potentials(
    eng: GBPEngine, gs: GroupState, rows: IntArray
) -> tuple[list[FloatArray], BoolArray, FloatArray, FloatArray]:
    """The kind's state advanced and its fused potentials at the current means: per slot
    the means ``(b, d_s)``, which rows are active ``(b,)``, ``η`` and ``v`` ``(D, b)``."""
    kind = gs.kind
    xs = [x.T for x in eng._means_per_slot(gs, rows)]  # per slot (b, d_s)
    params: dict[str, Any] = {k: np.take(v, rows, axis=0) for k, v in gs.params.items()}
    new = kind.advance(xs, params)
    if new:
        for k, v in new.items():
            gs.params[k][rows] = v
        params = {k: np.take(v, rows, axis=0) for k, v in gs.params.items()}
    skip, eta, vec = kind.rank1_potentials(xs, params)
    act = ~np.asarray(skip, dtype=bool).reshape(rows.size)
    return xs, act, eta, vec


def _send(
    eng: GBPEngine,
    gs: GroupState,
    sd: _Sending,
    inc: dict[int, Incoming],
    fresh: Sums | None,
) -> None:
    """Messages of the sending rows from their potentials (and, for a policy that reads
    them again, the potentials, points and noise levels stored); their per-variable
    sums are added to ``fresh`` (when not None)."""
    g = gs.g
    eta, vec, a_rows = sd.eta, sd.vec, sd.rows
    finite = np.count_nonzero(np.isfinite(vec)) == vec.size
    if not (finite and np.count_nonzero(np.isfinite(eta)) == eta.size):
        bad = np.flatnonzero(~(np.isfinite(vec).all(0) & np.isfinite(eta).all(0)))
        raise nonfinite_potential(eng, g, int(a_rows[bad[0]]))
    gs.linearized[a_rows] = True
    # under "always" the stored potentials and linearization points are never read
    # again (every update relinearizes): only a threshold policy's later generic
    # updates and its staleness test need them
    store = eng.opt.relinearize != "always"
    if store:
        x = np.concatenate([xi.T for xi in sd.x], axis=0)  # (D, b)
        gs.lin_mean[:, a_rows] = x if sd.loc is None else x[:, sd.loc]
        gs.pot_eta[:, a_rows] = eta
        gs.vec[:, a_rows] = vec
    # coordinates the potentials touch (an inter-robot factor: positions only)
    support = sup.supports(vec, gs.slot_idx)
    starts = [int(ix[0]) for ix in gs.slot_idx]
    if sd.loc is None:
        p_loc = sd.pos
    else:
        p_loc = sd.loc if sd.pos is None else sd.pos[sd.loc]
    tol = eng.opt.pivot_tolerance
    for s, c in enumerate(gs.cls):
        if not (store or gs.sends[s]):
            continue
        send_s = gs.send[a_rows, s]
        noise = sup.slot_noise(vec, starts[s], support[s])
        if store:
            gs.noise[s][a_rows] = noise
        n_send = np.count_nonzero(send_s)
        if n_send == 0:
            continue
        cl = eng.classes[c]
        C, cv = inc[1 - s]
        if p_loc is not None:
            C, cv = np.take(C, p_loc, axis=1), np.take(cv, p_loc, axis=1)
        lam, eta_s = sup.support_message(
            eta, vec, s, starts, g.dims, (C, cv), support, noise, cl.full, tol
        )
        if n_send != send_s.size:
            lam = np.where(send_s, lam, 0.0)
            eta_s = np.where(send_s, eta_s, 0.0)
        m = gs.off[s] + a_rows
        if gs.damping > 0.0:  # (1 - α)·new + α·old, as the generic update
            alpha = gs.damping
            lam = (1.0 - alpha) * lam + alpha * cl.msg_lam[:, m]
            eta_s = (1.0 - alpha) * eta_s + alpha * cl.msg_eta[:, m]
        cl.msg_lam[:, m] = lam
        cl.msg_eta[:, m] = eta_s
        if fresh is not None:
            part = scatter_sum(np.concatenate([lam, eta_s]), cl.target[m], cl.var.size)
            fresh[c] = part if c not in fresh else fresh[c] + part


def _clear_silenced(
    eng: GBPEngine, gs: GroupState, clear: IntArray, fresh: Sums | None
) -> Sums | None:
    """Skipped factors ``clear`` that still hold a message: zero it, or (damped) let it
    decay (see :func:`~gbp_gtsam.solvers.engine.state.decays`). Returns ``fresh``, or
    None when a decaying message is not in it."""
    decay = gs.damping > 0.0
    keep: BoolArray | None = None
    if decay:  # a silenced factor's damped message decays (see decays)
        keep = gs.silent[clear] + 1 < decays(gs.damping)
        if keep.any():
            fresh = None  # the decaying messages are not in the fresh sums
    for s, c in enumerate(gs.cls):
        if not gs.sends[s]:
            continue  # this slot never holds a message
        cl = eng.classes[c]
        idx = gs.off[s] + clear
        if keep is not None:
            cl.msg_lam[:, idx] = np.where(keep, gs.damping * cl.msg_lam[:, idx], 0.0)
            cl.msg_eta[:, idx] = np.where(keep, gs.damping * cl.msg_eta[:, idx], 0.0)
        else:
            cl.msg_lam[:, idx] = 0.0
            cl.msg_eta[:, idx] = 0.0
    return fresh
