"""The engine's options and its divergence error."""

from __future__ import annotations

from dataclasses import dataclass

from gbp_gtsam.gaussian import PIVOT_TOL, RANK_TOL


class GBPDivergenceError(FloatingPointError):
    """The GBP means went non-finite; ``partial`` holds the last finite state (set by
    :func:`~gbp_gtsam.solvers.solve_gbp`) and ``keys`` the GTSAM keys of the variables
    concerned."""

    def __init__(self, message: str, partial: object = None, keys: tuple[int, ...] = ()) -> None:
        super().__init__(message)
        self.partial = partial
        self.keys = tuple(int(k) for k in keys)


@dataclass(frozen=True)
class EngineOptions:
    """Knobs of the engine (see :class:`gbp_gtsam.solvers.GBPConfig` for meanings)."""

    damping: float = 0.0
    dropout: float = 0.0
    relinearize: str = "always"
    relinearize_threshold: float = 0.1
    pivot_tolerance: float = PIVOT_TOL
    rank_tolerance: float = RANK_TOL
