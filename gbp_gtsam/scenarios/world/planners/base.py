"""The global-planner interface and its failure type."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from gbp_gtsam.scenarios.world.map import Map


class NoPathFound(ValueError):
    """A planner found no collision-free path from ``start`` to ``goal`` within its budget."""

    def __init__(self, start: np.ndarray, goal: np.ndarray, budget: str, reason: str = "") -> None:
        self.start = np.asarray(start, float).copy()
        self.goal = np.asarray(goal, float).copy()
        self.budget = budget
        msg = (
            f"no path from start ({self.start[0]:.3f}, {self.start[1]:.3f}) to goal "
            f"({self.goal[0]:.3f}, {self.goal[1]:.3f}) within {budget}"
        )
        super().__init__(msg + (f": {reason}" if reason else ""))


@runtime_checkable
class GlobalPlanner(Protocol):
    """Anything with this ``plan`` method is a global planner."""

    def plan(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        world: Map,
        rng: np.random.Generator,
        clearance: float,
    ) -> np.ndarray:
        """A path from ``start`` ``(2,)`` to ``goal`` ``(2,)`` (m) keeping ``clearance`` (m).

        Returns:
            ``(n, 2)`` polyline, ``n >= 2``, first row ``start``, last row ``goal``.

        Raises:
            NoPathFound: when no path is found within the planner's budget.
        """
        ...


def as_point(p: np.ndarray | tuple[float, float], name: str) -> np.ndarray:
    """``p`` as a finite ``(2,)`` float array, or a ValueError naming it."""
    a = np.asarray(p, float)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite point of shape (2,), got {p!r}")
    return a
