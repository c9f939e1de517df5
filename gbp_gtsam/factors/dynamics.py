"""Constant-velocity dynamics factor with the white-noise-acceleration precision.

Between consecutive horizon variables ``x_k = [p_k, v_k]`` and ``x_{k+1}`` separated by
``Δt`` seconds::

    e = [p_k + Δt v_k - p_{k+1};  v_k - v_{k+1}]              (4,), rows: x, y, vx, vy
    Λ = [[12/Δt³, -6/Δt²], [-6/Δt², 4/Δt]] ⊗ σ_d⁻² I₂          (4, 4)

``Λ`` is the inverse of the process covariance ``Q = Qc ⊗ [[Δt³/3, Δt²/2], [Δt²/2, Δt]]``
of a double integrator driven by white acceleration noise of spectral density
``Qc = σ_d² I₂``; the ``12/Δt³`` block multiplies the *position* rows of ``e``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from gbp_gtsam.factors.kind import Array, FactorKind, Params


def wna_precision(dt: Array, sigma: float) -> Array:
    """White-noise-acceleration precision for 2-d ``[p, v]`` states.

    Args:
        dt: ``(B,)`` time steps in seconds, all > 0.
        sigma: ``σ_d``, square root of the acceleration noise spectral density
            (m s^-3/2).

    Returns:
        ``(B, 4, 4)`` precision, rows/columns ordered ``x, y, vx, vy``.
    """
    dt = np.asarray(dt, dtype=float).reshape(-1)
    if np.any(~np.isfinite(dt)) or np.any(dt <= 0):
        raise ValueError(f"dynamics factor: dt must be positive and finite, got {dt!r}")
    block = np.empty((dt.shape[0], 2, 2))
    block[:, 0, 0] = 12.0 / dt**3
    block[:, 0, 1] = block[:, 1, 0] = -6.0 / dt**2
    block[:, 1, 1] = 4.0 / dt
    # kron(block, I2): position rows first, then velocity rows.
    lam = np.einsum("bij,kl->bikjl", block, np.eye(2)).reshape(-1, 4, 4)
    info: Array = lam / sigma**2
    return info


@dataclass(frozen=True)
class DynamicsFactor(FactorKind):
    """Constant-velocity factor between two ``[x, y, vx, vy]`` variables.

    Args:
        sigma: ``σ_d`` (default 0.1, the paper's), see :func:`wna_precision`.

    Per-instance params: ``dt`` ``()``, seconds between the two variables (> 0).
    """

    sigma: float = 0.1

    name: ClassVar[str] = "dynamics"
    linear: ClassVar[bool] = True
    param_shapes: ClassVar[dict[str, tuple[int, ...]]] = {"dt": ()}

    def __post_init__(self) -> None:
        if not (np.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"dynamics factor: sigma must be positive, got {self.sigma}")

    @property
    def dims(self) -> tuple[int, ...]:
        return (4, 4)

    @property
    def residual_dim(self) -> int:
        return 4

    def error(self, xs: Sequence[Array], params: Params) -> tuple[Array, tuple[Array, ...]]:
        """``e`` ``(B, 4)``; Jacobians ``[[I, ΔtI], [0, I]]`` and ``-I`` ``(B, 4, 4)``."""
        x0 = np.asarray(xs[0], dtype=float)
        x1 = np.asarray(xs[1], dtype=float)
        dt = np.asarray(params["dt"], dtype=float).reshape(-1)
        batch = x0.shape[0]
        e = np.concatenate(
            [x0[:, :2] + dt[:, None] * x0[:, 2:] - x1[:, :2], x0[:, 2:] - x1[:, 2:]], axis=1
        )
        j0 = np.broadcast_to(np.eye(4), (batch, 4, 4)).copy()
        j0[:, 0, 2] = dt
        j0[:, 1, 3] = dt
        j1 = np.broadcast_to(-np.eye(4), (batch, 4, 4)).copy()
        return e, (j0, j1)

    def information(self, params: Params, batch: int) -> Array:
        """:func:`wna_precision` of each instance's ``dt``, ``(B, 4, 4)``."""
        dt = np.broadcast_to(np.asarray(params["dt"], dtype=float).reshape(-1), (batch,))
        return wna_precision(dt, self.sigma)
