"""Factor kinds of "a user's own", outside the package, for the planner-factor tests.

``StepSmoothing`` sits on consecutive horizon states (``on = "steps"``) and
``Spacing`` between two linked robots (``on = "pairs"``); the unary speed cap is the
worked example's own (``examples/planner_factor/my_factors.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from gbp_gtsam.factors import FactorKind

Array = np.ndarray


@dataclass(frozen=True)
class StepSmoothing(FactorKind):
    """e = v_{k+1} − v_k (2,) m/s between consecutive states: a linear acceleration
    penalty (σ m/s per step)."""

    sigma: float = 1.0
    name: ClassVar[str] = "step_smoothing"
    linear: ClassVar[bool] = True

    @property
    def dims(self) -> tuple[int, ...]:
        return (4, 4)

    @property
    def residual_dim(self) -> int:
        return 2

    def error(self, xs: list[Array], params: dict[str, Array]) -> tuple[Array, tuple[Array, Array]]:
        b = xs[0].shape[0]
        ja = np.zeros((b, 2, 4))
        ja[:, :, 2:] = -np.eye(2)
        return xs[1][:, 2:] - xs[0][:, 2:], (ja, -ja)

    def information(self, params: dict[str, Array], batch: int) -> Array:
        return np.broadcast_to(np.eye(2) / self.sigma**2, (batch, 2, 2))


@dataclass(frozen=True)
class Spacing(FactorKind):
    """e = |p_b − p_a| − d (1,) m: two robots' positions held ``d`` apart (σ m), a smooth
    formation-keeping term between linked robots."""

    sigma: float = 5.0
    name: ClassVar[str] = "spacing"
    param_shapes: ClassVar[dict[str, tuple[int, ...]]] = {"d": ()}

    @property
    def dims(self) -> tuple[int, ...]:
        return (4, 4)

    @property
    def residual_dim(self) -> int:
        return 1

    def error(self, xs: list[Array], params: dict[str, Array]) -> tuple[Array, tuple[Array, Array]]:
        diff = xs[1][:, :2] - xs[0][:, :2]
        dist = np.maximum(np.linalg.norm(diff, axis=1), 1e-9)
        u = diff / dist[:, None]
        jb = np.zeros((diff.shape[0], 1, 4))
        jb[:, 0, :2] = u
        return (dist - params["d"])[:, None], (-jb, jb)

    def information(self, params: dict[str, Array], batch: int) -> Array:
        return np.full((batch, 1, 1), self.sigma**-2)
