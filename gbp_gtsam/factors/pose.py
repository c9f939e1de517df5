"""Pose (anchor) factor: a strong prior on a full state.

The paper anchors the first and the last horizon variable of every robot with
σ = 1e-15 (precision 1e30·I). The factor is linear: ``e = x - target``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from gbp_gtsam.factors.kind import Array, FactorKind, Params


@dataclass(frozen=True)
class PoseFactor(FactorKind):
    """Prior ``x ~ N(target, σ² I)`` on one state variable.

    Args:
        sigma: standard deviation (state units: m and m/s), default 1e-15 as in the
            paper. The GTSAM noise model is an ``Isotropic`` one (never turned into a
            ``Constrained`` model), so linearisation and LM stay finite.
        dim: dimension of the state (4 for ``[x, y, vx, vy]``).

    Per-instance params: ``target`` ``(dim,)``, the anchored state.
    """

    sigma: float = 1e-15
    dim: int = 4

    name: ClassVar[str] = "pose"
    linear: ClassVar[bool] = True
    param_shapes: ClassVar[dict[str, tuple[int, ...]]] = {"target": (4,)}

    def __post_init__(self) -> None:
        if not (np.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"pose factor: sigma must be positive and finite, got {self.sigma}")
        if self.dim < 1:
            raise ValueError(f"pose factor: dim must be >= 1, got {self.dim}")
        if self.dim != 4:
            # param_shapes is a class attribute of the contract; shadow it per instance.
            object.__setattr__(self, "param_shapes", {"target": (self.dim,)})

    @property
    def dims(self) -> tuple[int, ...]:
        return (self.dim,)

    @property
    def residual_dim(self) -> int:
        return self.dim

    def error(self, xs: Sequence[Array], params: Params) -> tuple[Array, tuple[Array, ...]]:
        """``e = x - target`` ``(B, dim)``; Jacobian the identity ``(B, dim, dim)``."""
        x = np.asarray(xs[0], dtype=float)
        target = np.asarray(params["target"], dtype=float)
        e = x - target
        jac = np.broadcast_to(np.eye(self.dim), (x.shape[0], self.dim, self.dim)).copy()
        return e, (jac,)

    def information(self, params: Params, batch: int) -> Array:
        """``σ⁻² I`` for every instance, ``(B, dim, dim)``."""
        lam = np.eye(self.dim) / self.sigma**2
        return np.broadcast_to(lam, (batch, self.dim, self.dim)).copy()
