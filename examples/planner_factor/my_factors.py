"""A factor of your own in the planner: a speed cap, in its own module.

``SpeedLimitFactor`` is the kind ``docs/adding-a-factor.md`` writes (a one-sided hinge on the
speed of an ``[x, y, vx, vy]`` state). Nothing in ``gbp_gtsam`` names it: the scenario file
``junction_speed_limit.toml`` next to this module adds it to every robot's horizon graph with

    [[planning.factors]]
    kind = "my_factors:SpeedLimitFactor"
    on = "interior"
    options = { sigma = 0.05 }
    params = { v_max = 3.0 }

and ``run_speed_limit.py`` runs the junction with and without it and checks the planner
against the joint optimum with the factor in it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from gbp_gtsam.factors import FactorKind

Array = np.ndarray


@dataclass(frozen=True)
class SpeedLimitFactor(FactorKind):
    """Soft upper bound on the speed of an ``[x, y, vx, vy]`` state.

    Args:
        sigma: σ of the speed excess (m/s).

    Per-instance params: ``v_max`` ``()``, the speed limit (m/s).
    """

    sigma: float = 0.1

    name: ClassVar[str] = "speed_limit"
    param_shapes: ClassVar[dict[str, tuple[int, ...]]] = {"v_max": ()}

    def __post_init__(self) -> None:
        if not self.sigma > 0:
            raise ValueError(f"sigma = {self.sigma}: expected > 0 (m/s)")

    @property
    def dims(self) -> tuple[int, ...]:
        return (4,)

    @property
    def residual_dim(self) -> int:
        return 1

    def error(self, xs: list[Array], params: dict[str, Array]) -> tuple[Array, tuple[Array]]:
        v = xs[0][:, 2:]  # (B, 2) m/s
        speed = np.linalg.norm(v, axis=1)  # (B,)
        over = speed > params["v_max"]
        e = np.where(over, speed - params["v_max"], 0.0)[:, None]  # (B, 1)
        jac = np.zeros((v.shape[0], 1, 4))
        jac[:, 0, 2:] = np.where(over[:, None], v / np.maximum(speed, 1e-12)[:, None], 0.0)
        return e, (jac,)

    def information(self, params: dict[str, Array], batch: int) -> Array:
        return np.full((batch, 1, 1), self.sigma**-2)

    def skip(self, xs: list[Array], params: dict[str, Array]) -> Array:
        return np.linalg.norm(xs[0][:, 2:], axis=1) <= params["v_max"]
