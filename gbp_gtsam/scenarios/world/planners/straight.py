"""The straight-line "planner": ``[start, goal]`` (the original GBP planner's local-only mode)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gbp_gtsam.scenarios.world.planners.base import as_point

if TYPE_CHECKING:
    from gbp_gtsam.scenarios.world.map import Map


@dataclass(frozen=True)
class StraightLine:
    """Returns ``[start, goal]`` and checks nothing: obstacles are left to the local planner."""

    def plan(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        world: Map,
        rng: np.random.Generator,
        clearance: float,
    ) -> np.ndarray:
        """``(2, 2)`` polyline ``[start, goal]`` (m); ``world``, ``rng``, ``clearance`` unused."""
        return np.stack([as_point(start, "start"), as_point(goal, "goal")])
