"""``solve_gbp``: batched Gaussian belief propagation on any GTSAM factor graph."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import gtsam
import numpy as np

from gbp_gtsam.gaussian import PIVOT_TOL
from gbp_gtsam.solvers.engine import EngineOptions, GBPDivergenceError, GBPEngine
from gbp_gtsam.solvers.graph import analyse, key_name
from gbp_gtsam.solvers.result import IterationRecord, SolveResult
from gbp_gtsam.solvers.sweeps import FactorSchedule

#: A user schedule: for iteration ``t`` (1-based), the graph indices of the factors
#: that update. A sequence of index lists is cycled; a callable is called with ``t``.
Schedule = Sequence[Sequence[int]] | Callable[[int], Sequence[int]]


@dataclass(frozen=True)
class GBPConfig:
    """Options of :func:`solve_gbp`.

    Attributes:
        max_iterations: iterations to run at most.
        tolerance: converged when the largest change of any mean component in
            an iteration is below this (tangent-space units of the variables),
        precision_tolerance: ... and the largest relative change of any belief
            precision is below this, and every belief has full rank.
        damping: message damping α in [0, 1): new = (1-α)·computed + α·old.
        dropout: probability in [0, 1) that a factor skips its update in an iteration.
        relinearize: ``"always"`` (every update, at the current means),
            ``"threshold"`` (when a variable's mean moved more than
            ``relinearize_threshold`` since the factor's last linearisation) or
            ``"never"`` (linearise once). Linear kinds are linearised once in any case.
        relinearize_threshold: β of the ``"threshold"`` policy.
        schedule: None for synchronous flooding (every factor, every iteration),
            a :data:`Schedule`, or a :class:`~gbp_gtsam.solvers.sweeps.FactorSchedule`
            (``TreeSweep()``, ``ResidualPriority()``: every factor updates at least once
            in every ``schedule.period`` iterations).
        seed: seed of the generator used for dropout.
        track_error: evaluate the total factor-graph error after every iteration.
        pivot_tolerance: relative pivot floor of the batched Cholesky solves.
    """

    max_iterations: int = 200
    tolerance: float = 1e-10
    precision_tolerance: float = 1e-9
    damping: float = 0.0
    dropout: float = 0.0
    relinearize: str = "always"
    relinearize_threshold: float = 0.1
    schedule: Schedule | FactorSchedule | None = None
    seed: int = 0
    track_error: bool = True
    pivot_tolerance: float = PIVOT_TOL

    def __post_init__(self) -> None:
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations={self.max_iterations}; expected >= 1")
        if not self.tolerance >= 0:
            raise ValueError(f"tolerance={self.tolerance}; expected >= 0")
        if not 0.0 <= self.damping < 1.0:
            raise ValueError(f"damping={self.damping}; expected 0 <= damping < 1")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout={self.dropout}; expected 0 <= dropout < 1")
        if self.relinearize not in ("always", "threshold", "never"):
            raise ValueError(
                f"relinearize={self.relinearize!r}; expected 'always', 'threshold' or 'never'"
            )


def _schedule_masks(
    engine: GBPEngine, schedule: Schedule | FactorSchedule, t: int
) -> dict[int, np.ndarray]:
    """Per group, the ``(B,)`` mask of the factors that update at iteration ``t``.

    A :class:`~gbp_gtsam.solvers.sweeps.FactorSchedule` (tree sweeps, residual
    priority) chooses with the engine's state in view; a sequence of index lists is
    cycled; a callable gets ``t``.
    """
    if isinstance(schedule, FactorSchedule):
        return schedule.masks(engine, t)
    ids = schedule(t) if callable(schedule) else schedule[(t - 1) % len(schedule)]
    ids = np.asarray(list(ids), dtype=np.int64)
    masks = {}
    for gi, gs in enumerate(engine.groups):
        masks[gi] = np.isin(gs.g.source, ids)
    return masks


def solve_gbp(
    graph: gtsam.NonlinearFactorGraph,
    initial: gtsam.Values,
    config: GBPConfig | None = None,
) -> SolveResult:
    """Solve ``graph`` from ``initial`` by batched Gaussian belief propagation.

    Factors made from a :class:`~gbp_gtsam.factors.FactorKind` are linearised by
    the kind's batched kernel; every other factor through its own ``linearize()``.

    Returns:
        A :class:`SolveResult`: means, marginal covariances (the GBP beliefs, in
        the tangent space at the means), per-iteration history, wall time.

    Raises:
        ValueError: bad input (a graph key without an initial value or a value no
            factor touches, non-finite values, a variable without information, a
            constrained noise model), naming the key or factor.
        GBPDivergenceError: the means went non-finite (names key and iteration;
            ``.partial`` holds the result up to the last finite iteration).
    """
    config = config or GBPConfig()
    t0 = time.perf_counter()
    variables, groups = analyse(graph, initial)
    engine = GBPEngine(
        variables,
        groups,
        EngineOptions(
            damping=config.damping,
            dropout=config.dropout,
            relinearize=config.relinearize,
            relinearize_threshold=config.relinearize_threshold,
            pivot_tolerance=config.pivot_tolerance,
        ),
        rng=np.random.default_rng(config.seed),
    )
    history: list[IterationRecord] = []
    converged = False
    refresh_all = False
    for t in range(1, config.max_iterations + 1):
        masks = None if config.schedule is None else _schedule_masks(engine, config.schedule, t)
        try:
            change = engine.iterate(update=masks, relinearise_all=refresh_all)
        except GBPDivergenceError as exc:
            exc.partial = SolveResult(
                values=engine.values(),
                history=history,
                iterations=t - 1,
                wall_time=time.perf_counter() - t0,
                converged=False,
                solver="gbp",
            )
            raise
        err = engine.total_error() if config.track_error else float("nan")
        history.append(IterationRecord(t, err, change))
        if (
            change < config.tolerance
            and engine.lam_change < config.precision_tolerance
            and not engine.deficient_keys()
        ):
            # a lazily relinearised graph must also be at its own linearisation point
            if config.relinearize == "threshold" and engine.staleness() > config.tolerance:
                refresh_all = True
                continue
            converged = True
            break
        refresh_all = False
    engine.recentre()
    bad = engine.deficient_keys()
    if bad:
        names = ", ".join(key_name(k) for k in bad[:10])
        raise ValueError(
            f"variables with no information in some direction after {len(history)} GBP "
            f"iterations: {names} (their belief precision is singular)"
        )
    covs = engine.covariances()
    return SolveResult(
        values=engine.values(),
        history=history,
        iterations=len(history),
        wall_time=time.perf_counter() - t0,
        converged=converged,
        solver="gbp",
        covariances=covs,
    )
