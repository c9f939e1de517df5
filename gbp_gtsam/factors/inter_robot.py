"""Inter-robot (collision-avoidance) factor between two robots' states at one time.

With ``r = p_a - p_b`` and ``ρ = |r|``::

    h = 1 - ρ / d_safe   if ρ < d_safe,  else 0 (and the factor is skipped)
    dh/dp_a = -u / d_safe,  dh/dp_b = +u / d_safe,  u = r / ρ;  0 on velocities

Coincident positions (``ρ < 1e-9`` m): ``h = 1`` and the direction ``u`` falls back to
the relative velocity ``(v_a - v_b)/|v_a - v_b|`` (antisymmetric, so the two robots'
mirrored copies of the factor push the robots apart consistently), and if that is
also zero to ``+x`` (then the mirrored copies disagree; nothing symmetric exists).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from gbp_gtsam.factors.kind import Array, FactorKind, Params

#: Below this separation (m) two positions count as coincident.
COINCIDENT_EPS = 1e-9


@dataclass(frozen=True)
class InterRobotFactor(FactorKind):
    """Repulsion between variable k of robot a and variable k of robot b.

    Args:
        sigma: ``σ_i`` of the scalar residual (default 0.005).

    Per-instance params: ``d_safe`` ``()``, activation distance in metres (> 0);
    see :meth:`safety_distance`.
    """

    sigma: float = 0.005

    name: ClassVar[str] = "inter_robot"
    param_shapes: ClassVar[dict[str, tuple[int, ...]]] = {"d_safe": ()}

    def __post_init__(self) -> None:
        if not (np.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"inter-robot factor: sigma must be positive, got {self.sigma}")

    @staticmethod
    def safety_distance(
        radius_a: float | Array, radius_b: float | Array | None = None, multiplier: float = 2.2
    ) -> Array:
        """``d_safe = multiplier · (r_a + r_b) / 2`` (``r_b = r_a`` if omitted), metres."""
        ra = np.asarray(radius_a, dtype=float)
        rb = ra if radius_b is None else np.asarray(radius_b, dtype=float)
        return multiplier * 0.5 * (ra + rb)

    @property
    def dims(self) -> tuple[int, ...]:
        return (4, 4)

    @property
    def residual_dim(self) -> int:
        return 1

    def _geometry(self, xs: Sequence[Array], params: Params) -> tuple[Array, Array, Array]:
        """Separation ``ρ`` ``(B,)``, unit direction ``u`` ``(B, 2)``, ``d_safe`` ``(B,)``."""
        xa = np.asarray(xs[0], dtype=float)
        xb = np.asarray(xs[1], dtype=float)
        d_safe = np.asarray(params["d_safe"], dtype=float).reshape(-1)
        if np.any(d_safe <= 0):
            raise ValueError(f"inter-robot factor: d_safe must be positive, got {d_safe!r}")
        r = xa[:, :2] - xb[:, :2]
        rho = np.linalg.norm(r, axis=1)
        rv = xa[:, 2:] - xb[:, 2:]
        nv = np.linalg.norm(rv, axis=1)
        fallback = np.where(
            (nv > COINCIDENT_EPS)[:, None],
            rv / np.maximum(nv, COINCIDENT_EPS)[:, None],
            np.array([1.0, 0.0]),
        )
        coincident = rho < COINCIDENT_EPS
        u = np.where(coincident[:, None], fallback, r / np.maximum(rho, COINCIDENT_EPS)[:, None])
        return rho, u, d_safe

    def error(self, xs: Sequence[Array], params: Params) -> tuple[Array, tuple[Array, ...]]:
        """``h`` ``(B, 1)`` and Jacobians ``(B, 1, 4)`` for robot a and robot b."""
        rho, u, d_safe = self._geometry(xs, params)
        batch = rho.shape[0]
        inside = rho < d_safe
        h = np.where(inside, 1.0 - rho / d_safe, 0.0)
        g = np.where(inside[:, None], u / d_safe[:, None], 0.0)  # dρ/dp_a / d_safe
        ja = np.zeros((batch, 1, 4))
        jb = np.zeros((batch, 1, 4))
        ja[:, 0, :2] = -g
        jb[:, 0, :2] = g
        return h[:, None], (ja, jb)

    def information(self, params: Params, batch: int) -> Array:
        """``σ_i⁻²`` ``(B, 1, 1)``."""
        return np.full((batch, 1, 1), 1.0 / self.sigma**2)

    def skip(self, xs: Sequence[Array], params: Params) -> Array:
        """True where the robots are at least ``d_safe`` apart."""
        rho, _, d_safe = self._geometry(xs, params)
        return rho >= d_safe
