"""The inter-robot factor as a robot's own copy sees it: linearised at the other robot's
mean as last received over the radio link (the planner's kind for a link that may be down).

A planner owns one directed copy of the inter-robot factor per linked pair and horizon step
(see :mod:`gbp_gtsam.scenarios.planning.batched`); this kind is that copy. While its link is up
it is :class:`~gbp_gtsam.factors.InterRobotFactor` itself; while the link is down it sees
the other robot where it last heard of it (``seen``), not at its current mean.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from gbp_gtsam.factors.inter_robot import InterRobotFactor
from gbp_gtsam.factors.kind import Array, FactorKind, Linearization, Params


def seen_other(xs: Sequence[Array], params: Params) -> Array:
    """The other robot's state ``(B, 4)`` as a robot's copy of a shared factor sees it:
    ``params["seen"]`` where the link is down (``params["stale"]``), else ``xs[1]``."""
    stale = np.asarray(params["stale"], dtype=bool).reshape(-1)
    if stale.all():
        return np.asarray(params["seen"], dtype=float)
    if not stale.any():
        return np.asarray(xs[1], dtype=float)
    return np.where(stale[:, None], params["seen"], xs[1])


@dataclass(frozen=True)
class SeenInterRobot(FactorKind):
    """The inter-robot kind linearised at the *other* robot's mean as last received.

    Per-instance params: ``d_safe`` ``()``, ``stale`` ``()`` (bool: the link is down)
    and ``seen`` ``(4,)``, the other robot's state as last communicated. A stale copy
    sees the other robot at ``seen`` instead of ``xs[1]`` (its current mean, which an up
    link hears at every exchange).
    """

    base: InterRobotFactor = field(default_factory=InterRobotFactor)
    name: ClassVar[str] = "inter_robot_seen"
    param_shapes: ClassVar[dict[str, tuple[int, ...]]] = {
        "d_safe": (),
        "stale": (),
        "seen": (4,),
    }

    @property
    def dims(self) -> tuple[int, ...]:
        return self.base.dims

    @property
    def residual_dim(self) -> int:
        return self.base.residual_dim

    #: the other robot's state ``(B, 4)`` as this copy sees it (:func:`seen_other`)
    other = staticmethod(seen_other)

    def error(self, xs: Sequence[Array], params: Params) -> tuple[Array, tuple[Array, ...]]:
        return self.base.error((xs[0], self.other(xs, params)), {"d_safe": params["d_safe"]})

    def information(self, params: Params, batch: int) -> Array:
        return self.base.information(params, batch)

    def skip(self, xs: Sequence[Array], params: Params) -> Array:
        return self.base.skip((xs[0], self.other(xs, params)), {"d_safe": params["d_safe"]})

    def linearize(
        self, xs: Sequence[Array], params: Params, x0: Array | None = None
    ) -> Linearization:
        return self.base.linearize((xs[0], self.other(xs, params)), {"d_safe": params["d_safe"]})

    def rank1_potentials(
        self, xs: Sequence[Array], params: Params
    ) -> tuple[Array, Array, Array]:
        """:meth:`skip` and the rank-1 potentials of :meth:`linearize` from one geometry
        pass, batch last (the engine's fast path): ``skip`` ``(B,)``, ``η`` ``(8, B)``
        and the whitened row ``v`` ``(8, B)`` (``Λ = v vᵀ``), the same numbers as
        :meth:`linearize`'s ``eta`` and ``row``."""
        base = self.base
        if base.robust is not None:  # no fused path: the generic one, transposed
            lin = self.linearize(xs, params)
            assert lin.row is not None  # a scalar residual: the kind gives its row
            return self.skip(xs, params), lin.eta.T, lin.row.T
        xa = np.asarray(xs[0], dtype=float)
        xb = self.other(xs, params)
        rho, u, d_safe = base.geometry((xa, xb), {"d_safe": params["d_safe"]})
        B = rho.shape[0]
        inside = rho < d_safe
        h = np.where(inside, 1.0 - rho / d_safe, 0.0)
        g0 = np.where(inside, u[:, 0] / d_safe, 0.0)
        g1 = np.where(inside, u[:, 1] / d_safe, 0.0)
        lam_i = 1.0 / base.sigma**2
        rhs = -(g0 * (xa[:, 0] - xb[:, 0]) + g1 * (xa[:, 1] - xb[:, 1])) - h
        eta = np.zeros((8, B))
        row = np.zeros((8, B))
        sq = np.sqrt(lam_i)
        for i, gi in ((0, -g0), (1, -g1), (4, g0), (5, g1)):
            eta[i] = gi * lam_i * rhs
            row[i] = gi * sq
        return rho >= d_safe, eta, row

