"""The result every solver returns: means, marginals, history."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import gtsam
import numpy as np


@dataclass(frozen=True)
class IterationRecord:
    """One solver iteration.

    Attributes:
        iteration: 1-based iteration number.
        error: total factor-graph error ``sum 0.5 |e|^2_Σ`` at the means after it.
        max_change: largest tangent-space change of any variable's mean in it.
        seconds: wall time since the solve started, when the solver records it
            (:func:`~gbp_gtsam.solvers.outer.solve_gbp_lm`), else ``nan``.
    """

    iteration: int
    error: float
    max_change: float
    seconds: float = float("nan")


@dataclass
class SolveResult:
    """What :func:`solve_gbp` and :func:`solve_lm` return.

    Attributes:
        values: the means (or optimum) as ``gtsam.Values``.
        covariances: marginal covariance per key, in the tangent space at the mean
            (``(d, d)`` arrays). May be filled lazily by ``covariance_fn``.
        history: one :class:`IterationRecord` per iteration.
        iterations: number of iterations run.
        wall_time: seconds spent solving.
        converged: whether the solver reached its convergence criterion (GBP: a fixed
            point, every factor updated, every belief of full rank; see ``reason``).
        solver: ``"gbp"``, ``"lm"`` or ``"gtsam-lm"``.
        reason: how the solve ended, in words (why it did not converge, naming keys).
        singular_keys: keys whose belief is singular at the end (no marginal covariance:
            :meth:`marginal_covariance` raises for them).
    """

    values: gtsam.Values
    history: list[IterationRecord]
    iterations: int
    wall_time: float
    converged: bool
    solver: str
    covariances: dict[int, np.ndarray] = field(default_factory=dict)
    covariance_fn: Callable[[int], np.ndarray] | None = None
    reason: str = ""
    singular_keys: tuple[int, ...] = ()

    def marginal_covariance(self, key: int) -> np.ndarray:
        """Marginal covariance ``(d, d)`` of ``key`` (tangent space at the mean).

        Raises:
            ValueError: the key's belief is singular (some direction has no information).
            KeyError: no covariance for the key.
        """
        key = int(key)
        if key in self.singular_keys:
            raise ValueError(
                f"{gtsam.DefaultKeyFormatter(key)} has a singular belief (no information in "
                "some direction): it has no marginal covariance"
            )
        if key not in self.covariances:
            if self.covariance_fn is None:
                raise KeyError(f"no marginal covariance for key {gtsam.DefaultKeyFormatter(key)}")
            self.covariances[key] = np.asarray(self.covariance_fn(key))
        return self.covariances[key]

    @property
    def final_error(self) -> float:
        """Factor-graph error at the final means (``nan`` if no iteration ran)."""
        return self.history[-1].error if self.history else float("nan")
