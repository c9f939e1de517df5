"""Cancellation noise of Schur-complement messages: its level and its removal.

A message that should carry no information in some direction comes out of the
subtraction ``Λ_ss - Λ_sr M⁻¹ Λ_rs`` as rounding noise (~1e-16 of the factor's own
block ``Λ_ss``), possibly indefinite. Each factor keeps, per slot, a noise level:
:data:`NOISE_FLOOR` times the largest entry of its own block, from its linearization;
:func:`clean` zeroes the message entries below it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gbp_gtsam.solvers.engine.types import FloatArray, IntArray

#: Message entries below this fraction of the factor's own block are cancellation noise.
NOISE_FLOOR = 1e-12


def noise_levels(lam: FloatArray, dims: Sequence[int]) -> list[FloatArray]:
    """Per slot, the noise levels ``(B,)`` of potentials ``lam`` ``(D, D, B)`` whose slots
    have tangent dimensions ``dims`` (``sum(dims) = D``): :data:`NOISE_FLOOR` times the
    largest ``|Λ_ij|`` of the slot's own diagonal block. What
    :meth:`~gbp_gtsam.solvers.engine.GBPEngine.load_potentials` computes by default, for
    a caller that loads the same potentials many times."""
    out = []
    start = 0
    for d in dims:
        sl = slice(start, start + int(d))
        out.append(NOISE_FLOOR * np.abs(lam[sl, sl]).max(axis=(0, 1)))
        start += int(d)
    return out


def clean(lam: FloatArray, eta: FloatArray, thr: FloatArray, full: IntArray) -> FloatArray:
    """Zero the cancellation noise of Schur-complement messages, in place.

    Entries of the packed ``lam`` ``(T, B)`` with ``|Λ_ij| <= thr`` (the ``(B,)`` noise
    levels) are set to zero, and ``η`` ``(d, B)`` is zeroed on rows whose precision
    vanished (``full``: ``(d, d)`` packed index), so such a direction carries exactly
    no information. Returns ``η``.
    """
    np.copyto(lam, 0.0, where=np.abs(lam) <= thr)
    d = full.shape[0]
    diag = lam[full[np.arange(d), np.arange(d)]]
    if np.count_nonzero(diag) != diag.size:  # a row can only be all zero where its diagonal is
        dead = ~np.any(lam[full] != 0.0, axis=1)  # (d, B)
        eta = np.where(dead, 0.0, eta)
    return eta
