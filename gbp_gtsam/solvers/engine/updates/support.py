"""Update path: the support kernel (rank-1 potentials that touch few coordinates).

A rank-1 potential ``v vᵀ`` whose row ``v`` is zero outside a *support* (an
inter-robot factor's Jacobian touches positions, not velocities) gives messages whose
precision is zero off the support. Contract of :func:`support_message`: the message
to slot ``s`` of binary rank-1 factors whose rows vanish outside ``support[s]`` and
``support[r]`` (the coordinates of each slot :func:`supports` finds), noise-cleaned:
the numbers of :func:`~gbp_gtsam.solvers.engine.updates.rank1.rank1_message` (to
rounding), with the Cholesky factor, the products and the cleaning restricted to the
support. Used by the fused rank-1 path.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from gbp_gtsam.gaussian import schur_rows_rank1, schur_rows_rank1_support, tri_index
from gbp_gtsam.solvers.engine.noise import NOISE_FLOOR, clean
from gbp_gtsam.solvers.engine.types import FloatArray, Incoming, IntArray


def supports(vec: FloatArray, slot_idx: Sequence[IntArray]) -> list[IntArray]:
    """Per slot, the coordinates (within the slot) where some row of ``vec`` ``(D, b)`` is
    non-zero."""
    touched = (vec != 0.0).any(axis=1)
    return [np.flatnonzero(touched[ix[0] : ix[-1] + 1]) for ix in slot_idx]


def slot_noise(vec: FloatArray, start: int, support_s: IntArray) -> FloatArray:
    """Noise levels ``(b,)`` of a slot (its first coordinate ``start``): the slot's largest
    ``|v_i v_j|`` is its largest ``v_i²`` over its support, times the noise floor."""
    rows_s = start + support_s
    vs = np.abs(vec[rows_s[0]]) if rows_s.size else np.zeros(vec.shape[1])
    for i in rows_s[1:]:
        vs = np.maximum(vs, np.abs(vec[i]))
    out: FloatArray = NOISE_FLOOR * (vs * vs)
    return out


def support_message(
    eta: FloatArray,
    vec: FloatArray,
    s: int,
    starts: Sequence[int],
    dims: Sequence[int],
    inc_r: Incoming,
    support: Sequence[IntArray],
    noise: FloatArray,
    full: IntArray,
    tol: float,
) -> tuple[FloatArray, FloatArray]:
    """Packed message ``(T, b)`` and information ``(d_s, b)`` to slot ``s`` of binary
    factors with rank-1 potentials ``(v vᵀ, η)`` (``vec``, ``eta`` ``(D, b)``) whose rows
    vanish outside ``support`` (per slot, see :func:`supports`); ``inc_r``: the other
    slot's incoming message. A full support runs the dense rank-1 kernel."""
    r = 1 - s
    geom = (starts[s], dims[s], starts[r], dims[r], inc_r[0], inc_r[1])
    if support[r].size < dims[r]:
        lam, eta_s = schur_rows_rank1_support(
            eta, vec, *geom, support[s].tolist(), support[r].tolist(), tol
        )
    else:
        lam, eta_s = schur_rows_rank1(None, eta, vec, *geom, tol)
    if support[s].size < dims[s]:
        eta_s = clean_support(lam, eta_s, noise, full, support[s])
    else:
        eta_s = clean(lam, eta_s, noise, full)
    return lam, eta_s


@functools.cache
def support_index(d: int, support: tuple[int, ...]) -> tuple[IntArray, IntArray, IntArray]:
    """For packed ``(d, d)`` matrices and a coordinate ``support``: the packed rows of the
    support block, its ``(k, k)`` packed index into those rows, the coordinates off it."""
    full = tri_index(d)[2]
    sup = np.asarray(support, dtype=np.int64)
    sub = full[np.ix_(sup, sup)]
    rows = np.unique(sub)
    return rows, np.searchsorted(rows, sub), np.setdiff1d(np.arange(d), sup)


def clean_support(
    lam: FloatArray, eta: FloatArray, thr: FloatArray, full: IntArray, support: IntArray
) -> FloatArray:
    """:func:`~gbp_gtsam.solvers.engine.noise.clean` for a message that is exactly zero off
    ``support`` (the coordinates a rank-1 potential touches): the support block is
    cleaned as a message of its own, and ``η`` is zero off it (as ``clean`` makes it
    there: no precision)."""
    rows, sub, off = support_index(full.shape[0], tuple(int(i) for i in support))
    block = lam[rows]
    eta_s = clean(block, eta[support], thr, sub)
    lam[rows] = block
    eta[support] = eta_s
    if off.size:
        eta[off] = 0.0
    return eta
