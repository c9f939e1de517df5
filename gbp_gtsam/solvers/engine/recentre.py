"""Manifold re-centring: origins moved to the current means, messages shifted.

In the old chart a Gaussian ``(η, Λ)`` over ``ξ`` becomes ``(η - Λμ, Λ)`` over
``ξ - μ``: messages, incoming messages, beliefs (and their per-group sums), and stored
potentials that are read again (all but those of nonlinear groups under ``"always"``,
which relinearize before every use). Means become 0. The work is proportional to the
variables that moved (a sparse schedule moves few).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import gtsam
import numpy as np

from gbp_gtsam import lie
from gbp_gtsam.gaussian import matvec
from gbp_gtsam.solvers.engine.state import VariableClass
from gbp_gtsam.solvers.engine.types import BoolArray, FloatArray, IntArray

if TYPE_CHECKING:
    from gbp_gtsam.solvers.engine.coordinator import GBPEngine

#: Per class index, ``(moved local variables, their tangent means (d, n))``.
Shifts = dict[int, tuple[IntArray, FloatArray]]


def recentre(eng: GBPEngine) -> None:
    """Move every manifold origin to its current mean and shift what lives in its chart
    (see the module docstring)."""
    if not eng.manifold.size:
        return
    shifts, moved_any = _moved(eng)
    if not shifts:
        return
    _move_origins(eng, shifts)
    for c, (loc, m) in shifts.items():
        _shift_class(eng.classes[c], loc, m)
    _shift_potentials(eng, shifts, moved_any)
    eng._values_cache = None


def _moved(eng: GBPEngine) -> tuple[Shifts, BoolArray]:
    """The manifold variables whose tangent mean is not zero, per class, and a ``(V,)``
    mask of them."""
    moved_any = np.zeros(len(eng.vars.dims), dtype=bool)
    shifts: Shifts = {}
    for c, cl in enumerate(eng.classes):
        if cl.man.size == 0:
            continue
        m = np.take(cl.mean, cl.man, axis=1)  # (solves pending means first)
        nz = np.flatnonzero(np.any(m != 0.0, axis=0))
        if not nz.size:
            continue
        shifts[c] = (cl.man[nz], m[:, nz])
        moved_any[cl.var[cl.man[nz]]] = True
    return shifts, moved_any


def _move_origins(eng: GBPEngine, shifts: Shifts) -> None:
    """Retract the origins of the moved variables by their tangent means."""
    for name, entry in eng.lie.items():
        ids = entry[0]
        c = int(eng.cls_of_var[ids[0]])
        if c not in shifts:
            continue
        loc, m = shifts[c]
        rows = eng.lie_pos[eng.classes[c].var[loc]]
        mine = rows >= 0  # (a class may hold several groups' variables)
        mine &= eng.space[eng.classes[c].var[loc]] == name
        if mine.any():
            r = rows[mine]
            entry[1][r] = lie.GROUPS[name].retract(entry[1][r], m[:, mine].T)
    if eng.other.size:
        delta = gtsam.VectorValues()
        for i in eng.other:
            delta.insert(int(eng.vars.keys[i]), eng.mean_of(int(i)))
        eng.origins = eng.origins.retract(delta)


def _shift_class(cl: VariableClass, loc: IntArray, m: FloatArray) -> None:
    """Shift the messages, incoming messages, beliefs and group sums of a class whose
    variables ``loc`` moved by ``m`` ``(d, n)``; their means become 0."""
    V = cl.var.size
    if loc.size > V // 4:  # most variables moved: shift every column
        dv = np.zeros((cl.d, V))
        dv[:, loc] = m
        dm = dv[:, cl.target]
        shift_packed(cl.msg, dm, cl.full)
        shift_packed(cl.inc, dm, cl.full)
        shift_packed(cl.bel, dv, cl.full)
        for part in cl.part.values():
            if part is not None and part.size:
                shift_packed(part, dv, cl.full)
    else:  # only the columns of the moved variables and their messages
        where = np.full(V, -1, dtype=np.int64)
        where[loc] = np.arange(loc.size)
        pos = where[cl.target]
        cols = np.flatnonzero(pos >= 0)
        dm = m[:, pos[cols]]
        shift_columns(cl.msg, cols, dm, cl.full)
        shift_columns(cl.inc, cols, dm, cl.full)
        shift_columns(cl.bel, loc, m, cl.full)
        for part in cl.part.values():
            if part is not None and part.size:
                shift_columns(part, loc, m, cl.full)
    cl._mean[:, loc] = 0.0


def _shift_potentials(eng: GBPEngine, shifts: Shifts, moved_any: BoolArray) -> None:
    """Shift the stored potentials (those read again) and linearization points of the
    factors on moved variables."""
    fresh = eng.opt.relinearize == "always"
    dvs = {}
    for c, (loc, m) in shifts.items():
        dv = np.zeros((eng.classes[c].d, eng.classes[c].var.size))
        dv[:, loc] = m
        dvs[c] = dv
    for gs in eng.groups:
        if gs.g.size == 0 or not any(c in shifts for c in gs.cls):
            continue
        rows = np.flatnonzero(moved_any[gs.g.var].any(axis=1))
        if not rows.size:
            continue
        keep_pot = not (fresh and not gs.g.linear)  # potentials read before relinearizing
        if not keep_pot and not gs.has_lin_mean:
            continue
        parts = []
        for s, c in enumerate(gs.cls):
            if c in dvs:
                parts.append(dvs[c][:, eng.loc[gs.g.var[rows, s]]])
            else:
                parts.append(np.zeros((gs.g.dims[s], rows.size)))
        dstack = np.concatenate(parts, axis=0) if len(parts) > 1 else parts[0]
        whole = rows.size == gs.g.size
        sel = slice(None) if whole else rows
        if keep_pot:
            if whole:
                gs.pot_eta -= matvec(gs.pot_lam, dstack)
            else:
                gs.pot_eta[:, rows] -= matvec(gs.pot_lam[:, :, rows], dstack)
            gs.pair_P = None
        gs.lin_mean[:, sel] -= dstack


def shift_packed(a: FloatArray, dx: FloatArray, full: IntArray) -> None:
    """``η -= Λ dx`` in place on ``a`` ``(T + d, n)`` (packed precision rows over
    information rows, ``full``: ``(d, d)`` packed index), ``dx`` ``(d, n)``: the
    change of chart of re-centring. Row by row, without unpacking ``Λ``."""
    d = full.shape[0]
    T = a.shape[0] - d
    if a.shape[1] <= _SMALL:  # a few columns: one gather and einsum, not d² row updates
        a[T:] -= np.einsum("ijn,jn->in", a[full], dx)
        return
    for i in range(d):
        row = a[T + i]
        for j in range(d):
            row -= a[full[i, j]] * dx[j]


#: up to this many columns :func:`shift_packed` gathers ``Λ`` ``(d, d, n)`` and uses one
#: einsum (a Pose3 class of 5 variables: d² = 36 row updates were 1/5 of an iteration)
_SMALL = 256


def shift_columns(a: FloatArray, cols: IntArray, dx: FloatArray, full: IntArray) -> None:
    """:func:`shift_packed` on columns ``cols`` of ``a`` only (``dx`` ``(d, len(cols))``)."""
    if not cols.size:
        return
    sub = np.take(a, cols, axis=1)
    shift_packed(sub, dx, full)
    d = full.shape[0]
    a[-d:, cols] = sub[-d:]
