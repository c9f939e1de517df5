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

from gbp_gtsam.factors.kind import Array, FactorKind, Linearization, Params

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
        d_safe: Array = multiplier * 0.5 * (ra + rb)
        return d_safe

    @property
    def dims(self) -> tuple[int, ...]:
        return (4, 4)

    @property
    def residual_dim(self) -> int:
        return 1

    def geometry(self, xs: Sequence[Array], params: Params) -> tuple[Array, Array, Array]:
        """Separation ``ρ = |p_a − p_b|`` ``(B,)`` (m), unit direction ``u`` ``(B, 2)`` from
        robot b to robot a, and ``d_safe`` ``(B,)`` (m), for states ``xs = (x_a, x_b)``
        ``(B, 4)`` each and ``params["d_safe"]``: what :meth:`error`, :meth:`skip` and
        :meth:`linearize` are built from (e.g. for a kind that fuses them). Robots closer
        than ``COINCIDENT_EPS`` take ``u`` along their relative velocity (else ``x``).
        Raises ``ValueError`` unless every ``d_safe`` is positive."""
        xa = np.asarray(xs[0], dtype=float)
        xb = np.asarray(xs[1], dtype=float)
        d_safe = np.asarray(params["d_safe"], dtype=float).reshape(-1)
        if np.any(d_safe <= 0):
            raise ValueError(f"inter-robot factor: d_safe must be positive, got {d_safe!r}")
        rx = xa[:, 0] - xb[:, 0]
        ry = xa[:, 1] - xb[:, 1]
        rho = np.sqrt(rx * rx + ry * ry)
        coincident = rho < COINCIDENT_EPS
        u = np.empty((rho.shape[0], 2))
        np.divide(rx, np.maximum(rho, COINCIDENT_EPS), out=u[:, 0])
        np.divide(ry, np.maximum(rho, COINCIDENT_EPS), out=u[:, 1])
        if coincident.any():
            rv = xa[coincident, 2:] - xb[coincident, 2:]
            nv = np.linalg.norm(rv, axis=1)
            u[coincident] = np.where(
                (nv > COINCIDENT_EPS)[:, None],
                rv / np.maximum(nv, COINCIDENT_EPS)[:, None],
                np.array([1.0, 0.0]),
            )
        return rho, u, d_safe

    def error(self, xs: Sequence[Array], params: Params) -> tuple[Array, tuple[Array, ...]]:
        """``h`` ``(B, 1)`` and Jacobians ``(B, 1, 4)`` for robot a and robot b."""
        rho, u, d_safe = self.geometry(xs, params)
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
        rho, _, d_safe = self.geometry(xs, params)
        return rho >= d_safe

    def linearize(
        self, xs: Sequence[Array], params: Params, x0: Array | None = None
    ) -> Linearization:
        """:meth:`FactorKind.linearize` written out for this rank-1 kind (same math).

        ``J = [-g, 0, g, 0]`` with ``g = u / d_safe`` inside ``d_safe`` (0 outside, where
        the factor is skipped and everything is zero), ``Λ_f = λ J Jᵀ``,
        ``η_f = λ J (J x0 - h)``, ``row = √λ J``.
        """
        if self.robust is not None or x0 is not None:  # x0: another chart point
            return super().linearize(xs, params, x0)
        xa = np.asarray(xs[0], dtype=float)
        xb = np.asarray(xs[1], dtype=float)
        rho, u, d_safe = self.geometry((xa, xb), params)
        B = rho.shape[0]
        inside = rho < d_safe
        h = np.where(inside, 1.0 - rho / d_safe, 0.0)
        g = np.where(inside[:, None], u / d_safe[:, None], 0.0)
        J = np.zeros((B, 8))
        J[:, :2] = -g
        J[:, 4:6] = g
        lam_i = 1.0 / self.sigma**2
        # J x0 - h, with J x0 = -g . (p_a - p_b)
        rhs = -(g[:, 0] * (xa[:, 0] - xb[:, 0]) + g[:, 1] * (xa[:, 1] - xb[:, 1])) - h
        Jl = J * lam_i
        lam = Jl[:, :, None] * J[:, None, :]
        eta = Jl * rhs[:, None]
        err = 0.5 * (lam_i * h * h)
        row = J * np.sqrt(lam_i)
        return Linearization(eta=eta, lam=lam, active=inside, error=err, row=row)
