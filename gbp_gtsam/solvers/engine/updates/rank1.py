"""Update path: rank-1 potentials, messages by Sherman–Morrison.

Contract of :func:`rank1_message`: for binary factors with a scalar residual, whose
potentials are ``(Λ = v vᵀ, η)`` with ``v`` the whitened Jacobian row, the message to
slot ``s`` given the incoming message on the other slot ``r``: the Schur complement
``Λ_ss − Λ_sr (Λ_rr + C_r)⁻¹ Λ_rs`` and its information vector, noise-cleaned; the
numbers :func:`gbp_gtsam.solvers.engine.updates.generic.binary_message` gives on
``v vᵀ`` (to rounding), without forming ``v vᵀ``. Used by the generic update for a
group kept as rank 1 (:attr:`GroupState.rank1 <gbp_gtsam.solvers.engine.state.GroupState>`).
"""

from __future__ import annotations

from collections.abc import Sequence

from gbp_gtsam.gaussian import schur_rows_rank1
from gbp_gtsam.solvers.engine.noise import clean
from gbp_gtsam.solvers.engine.types import FloatArray, Incoming, IntArray


def rank1_message(
    q: FloatArray,
    vec: FloatArray,
    s: int,
    starts: Sequence[int],
    dims: Sequence[int],
    inc_r: Incoming,
    noise: FloatArray,
    full: IntArray,
    tol: float,
) -> tuple[FloatArray, FloatArray]:
    """Packed message ``(T, b)`` and information ``(d_s, b)`` to slot ``s`` (0 or 1) of
    ``b`` binary factors: ``q`` ``(D, b)`` their information vectors, ``vec`` ``(D, b)``
    their whitened rows, ``starts``/``dims`` each slot's first coordinate and dimension,
    ``inc_r`` the other slot's incoming message (packed ``Λ``, ``η``), ``noise`` ``(b,)``
    the slot's noise levels, ``full`` its ``(d, d)`` packed index, ``tol`` the pivot
    tolerance."""
    r = 1 - s
    lam, eta = schur_rows_rank1(
        None, q, vec, starts[s], dims[s], starts[r], dims[r], inc_r[0], inc_r[1], tol
    )
    return lam, clean(lam, eta, noise, full)
