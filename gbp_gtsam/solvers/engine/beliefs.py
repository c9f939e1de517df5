"""Beliefs and means: messages summed per variable, then a Newton step of the means.

Each group's messages into a class are summed per variable once (``cl.part``) and
kept until the group updates again, so an iteration in which only some groups update
re-sums only theirs; a group's rows that sent nothing (skipped factors, whose messages
are zero) are left out of its sum. When few rows of a group update, the change of
their messages is added to the group's sum instead (:func:`add_message_changes`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gbp_gtsam.gaussian import newton_step_packed
from gbp_gtsam.solvers.engine.layout import block_view, scatter_sum
from gbp_gtsam.solvers.engine.options import GBPDivergenceError
from gbp_gtsam.solvers.engine.types import FloatArray, IntArray
from gbp_gtsam.solvers.graph import key_name

if TYPE_CHECKING:
    from gbp_gtsam.solvers.engine.coordinator import GBPEngine


def update_beliefs(eng: GBPEngine, c: int, means: bool = True) -> float:
    """Beliefs of class ``c`` from its messages, then (``means``) a Newton step of the
    means; returns the largest step (0 when ``means`` is False)."""
    cl = eng.classes[c]
    d, V = cl.d, cl.var.size
    if V == 0:
        return 0.0
    stale = [gi for gi, p in cl.part.items() if p is None]
    if not stale and not cl.dirty and cl.part:
        # no message changed: beliefs are where they were (means may be pending)
        return eng._solve_means(c) if means else 0.0
    for gi in stale:
        cl.part[gi] = group_sum(eng, c, gi)
    parts = [p for p in cl.part.values() if p is not None and p.size]
    if parts:
        bel = parts[0].copy()  # (T + d, V): packed precisions over information
        for p in parts[1:]:
            bel += p
    else:
        bel = np.zeros((cl.T + d, V))
    if means:  # the convergence measure of a caller that watches the iterations
        lam = bel[: cl.T]
        scale = np.abs(lam).max(axis=0)
        rel = np.abs(lam - cl.bel_lam).max(axis=0) / np.where(scale > 0, scale, 1.0)
        eng.lam_change = max(eng.lam_change, float(rel.max()))
    # a mean moves only where its belief did (the Newton step of an unchanged
    # belief is rounding): the step is solved for those variables only
    cl.pending |= (bel != cl.bel).any(axis=0)
    cl.set_bel(bel)
    cl.dirty = False
    return eng._solve_means(c) if means else 0.0


def solve_means(eng: GBPEngine, c: int) -> float:
    """Newton step of the means of class ``c`` whose beliefs changed since the last
    solve (the step of an unchanged belief is rounding); returns the largest step."""
    cl = eng.classes[c]
    V = cl.var.size
    moved = np.flatnonzero(cl.pending)
    if moved.size == 0:
        return 0.0
    lam, eta = cl.bel_lam, cl.bel_eta
    every = moved.size == V
    if not every:
        lam = np.take(lam, moved, axis=1)
        eta = np.take(eta, moved, axis=1)
    mean = cl._mean if every else np.take(cl._mean, moved, axis=1)
    step, deficient = newton_step_packed(
        lam, eta, mean, eng.opt.pivot_tolerance, eng.opt.rank_tolerance
    )
    if np.count_nonzero(deficient):  # a belief without full rank keeps its whole previous mean
        step[:, deficient] = 0.0
    new = mean + step
    if np.count_nonzero(np.isfinite(new)) != new.size:
        bad = np.flatnonzero(~np.all(np.isfinite(new), axis=0))
        bad = bad if every else moved[bad]
        keys = tuple(int(eng.vars.keys[cl.var[b]]) for b in bad)
        raise GBPDivergenceError(
            f"GBP mean of {key_name(keys[0])} became non-finite at iteration {eng.iteration}",
            keys=keys,
        )
    change = float(np.abs(step).max()) if step.size else 0.0
    if every:
        cl.deficient = deficient
        cl.mean = new
    else:
        cl.deficient = cl.deficient.copy()
        cl.deficient[moved] = deficient
        cl.mean = cl._mean.copy()
        cl._mean[:, moved] = new
    cl.pending = np.zeros(V, dtype=bool)
    return change


def group_sum(eng: GBPEngine, c: int, gi: int) -> FloatArray:
    """The messages of group ``gi`` into class ``c`` summed per variable, ``(T + d, V_c)``
    (``(0, V_c)``: all zero)."""
    gs, cl = eng.groups[gi], eng.classes[c]
    V, B = cl.var.size, gs.g.size
    out: FloatArray | None = None
    for s, cs in enumerate(gs.cls):
        if cs != c:
            continue
        send = gs.send[:, s]
        idx: IntArray | slice
        if np.count_nonzero(gs.sent) == B and np.count_nonzero(send) == B:
            if B == cl.target.size:  # the whole class: no gather
                idx, msg = slice(None), cl.msg
            else:
                idx = slice(gs.off[s], gs.off[s] + B)
                msg = cl.msg[:, idx]
        else:
            idx = gs.off[s] + np.flatnonzero(gs.sent & send)
            if idx.size == 0:
                continue
            msg = np.take(cl.msg, idx, axis=1)
        R = msg.shape[0]
        blocks = gs.blocks[s] if isinstance(idx, slice) and gs.unique_slot[s] else None
        if blocks is not None:  # regular blocks of variables: strided views, no gather
            src = msg.reshape(R, blocks[1], blocks[2])
            if out is None:
                out = np.zeros((R, V))
                block_view(out, blocks)[...] = src
            else:
                dst = block_view(out, blocks)
                dst += src
            continue
        tgt = cl.target[idx]
        if gs.unique_slot[s]:  # each variable receives at most one of the slot's messages
            if out is None:
                out = np.zeros((R, V))
                out[:, tgt] = msg
            else:
                out[:, tgt] += msg
            continue
        summed = scatter_sum(msg, tgt, V)
        if out is None:
            out = summed
        else:
            out += summed
    return np.zeros((0, V)) if out is None else out


def old_messages(eng: GBPEngine, gi: int, rows: IntArray | None) -> list[FloatArray] | None:
    """The messages of ``rows`` of group ``gi`` before an update, when few rows update
    and the group's sums exist (see :func:`add_message_changes`); else None."""
    gs = eng.groups[gi]
    if rows is None or rows.size * 8 > gs.g.size:
        return None
    parts = [eng.classes[c].part.get(gi) for c in gs.cls]
    if any(p is None or p.size == 0 for p in parts):
        return None
    return [np.take(eng.classes[c].msg, gs.off[s] + rows, axis=1) for s, c in enumerate(gs.cls)]


def add_message_changes(eng: GBPEngine, gi: int, rows: IntArray, old: list[FloatArray]) -> None:
    """Add the change of the messages of ``rows`` to group ``gi``'s per-variable sums
    (``cl.part``) in place; the class's beliefs are then re-summed from the parts."""
    gs = eng.groups[gi]
    for s, c in enumerate(gs.cls):
        cl = eng.classes[c]
        m = gs.off[s] + rows
        delta = np.take(cl.msg, m, axis=1) - old[s]
        part = cl.part[gi]
        assert part is not None  # (checked by old_messages)
        R = part.shape[0]
        np.add.at(part, (np.arange(R)[:, None], cl.target[m][None, :]), delta)
        cl.dirty = True
