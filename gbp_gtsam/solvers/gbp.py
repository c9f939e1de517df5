"""``solve_gbp``: batched Gaussian belief propagation on any GTSAM factor graph."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import gtsam
import numpy as np

from gbp_gtsam.gaussian import PIVOT_TOL, RANK_TOL
from gbp_gtsam.solvers import endings
from gbp_gtsam.solvers.engine import EngineOptions, GBPDivergenceError, GBPEngine
from gbp_gtsam.solvers.graph import (
    FactorGroup,
    Variables,
    analyse,
    key_name,
    restore_fixed_points,
)
from gbp_gtsam.solvers.identifiability import check_identifiable
from gbp_gtsam.solvers.jacobian_check import Mismatch, check_jacobians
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
        tolerance: an iteration is *still* when the largest change of any mean
            component in it is below this (tangent-space units of the variables) ...
        precision_tolerance: ... and the largest relative change of any belief
            precision is below this. Converged = a run of still iterations in which
            every factor has had its update (a whole cycle of a schedule; with dropout,
            until each factor has been let through), with every belief of full rank.
        damping: message damping α in [0, 1): new = (1-α)·computed + α·old.
        dropout: probability in [0, 1) that a factor skips its update in an iteration.
        relinearize: ``"always"`` (every update, at the current means),
            ``"threshold"`` (when a variable's mean moved more than
            ``relinearize_threshold`` since the factor's last linearization) or
            ``"never"`` (linearize once). Linear kinds are linearized once in any case.
        relinearize_threshold: β of the ``"threshold"`` policy.
        schedule: None for synchronous flooding (every factor, every iteration),
            a :data:`Schedule`, or a :class:`~gbp_gtsam.solvers.sweeps.FactorSchedule`
            (``TreeSweep()``, ``ResidualPriority()``: every factor updates at least once
            in every ``schedule.period`` iterations).
        seed: seed of the generator used for dropout.
        track_error: evaluate the total factor-graph error after every iteration.
        pivot_tolerance: relative pivot floor of the batched Cholesky solves.
        rank_tolerance: a belief whose pivot is below this fraction of its largest
            diagonal entry is rank-deficient (rounding noise is not information).
        check_information: before iterating, refuse variables that no factor can ever
            inform (:mod:`~gbp_gtsam.solvers.identifiability`).
        check_jacobians: before iterating, compare user-written factors' Jacobians with a
            finite difference (:mod:`~gbp_gtsam.solvers.jacobian_check`; warns).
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
    rank_tolerance: float = RANK_TOL
    check_information: bool = True
    check_jacobians: bool = True

    def __post_init__(self) -> None:
        for name in ("track_error", "check_information", "check_jacobians"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}={getattr(self, name)!r}; expected True or False")
        if (isinstance(self.seed, bool | np.bool_) or not isinstance(self.seed, int | np.integer)
                or self.seed < 0):
            raise ValueError(f"seed={self.seed!r}; expected an integer >= 0")
        object.__setattr__(self, "seed", int(self.seed))  # numpy integers are seeds too
        for name in ("damping", "dropout"):
            if isinstance(getattr(self, name), bool) or not isinstance(
                getattr(self, name), int | float
            ):
                raise ValueError(f"{name}={getattr(self, name)!r}; expected a number in [0, 1)")
        if isinstance(self.max_iterations, bool) or not isinstance(self.max_iterations, int):
            raise ValueError(f"max_iterations={self.max_iterations!r}; expected an integer >= 1")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations={self.max_iterations}; expected >= 1")
        for name in ("tolerance", "precision_tolerance", "relinearize_threshold"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name}={v!r}; expected a finite number >= 0")
        for name in ("pivot_tolerance", "rank_tolerance"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0 <= v < 1):
                raise ValueError(f"{name}={v!r}; expected 0 <= {name} < 1")
        sched = self.schedule
        if sched is not None and not callable(sched) and not isinstance(sched, FactorSchedule):
            if len(sched) == 0:
                raise ValueError("schedule is empty; expected at least one list of factor indices")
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
    named = schedule(t) if callable(schedule) else schedule[(t - 1) % len(schedule)]
    ids = np.asarray(list(named), dtype=np.int64)
    masks = {}
    for gi, gs in enumerate(engine.groups):
        assert gs.g.source is not None  # (set by FactorGroup)
        masks[gi] = np.isin(gs.g.source, ids)
    return masks


def _check_schedule(schedule: Schedule | FactorSchedule | None, n: int) -> None:
    """A sequence schedule must name valid factor indices and update every factor."""
    if schedule is None or callable(schedule) or isinstance(schedule, FactorSchedule):
        return
    seen = np.zeros(n, dtype=bool)
    for t, named in enumerate(schedule, start=1):
        ids = np.asarray(list(named), dtype=np.int64)
        bad = ids[(ids < 0) | (ids >= n)]
        if bad.size:
            raise ValueError(
                f"schedule entry {t} names factor {int(bad[0])}; the graph's factors are "
                f"0 .. {n - 1}"
            )
        seen[ids] = True
    if not seen.all():
        never = np.flatnonzero(~seen)
        raise ValueError(
            f"the schedule never updates factor(s) {never[:10].tolist()}"
            + (f" and {never.size - 10} more" if never.size > 10 else "")
            + ": GBP would ignore them"
        )


def solve_gbp(
    graph: gtsam.NonlinearFactorGraph,
    initial: gtsam.Values,
    config: GBPConfig | None = None,
) -> SolveResult:
    """Solve ``graph`` from ``initial`` by batched Gaussian belief propagation.

    Factors made from a :class:`~gbp_gtsam.factors.FactorKind` are linearized by
    the kind's batched kernel; every other factor through its own ``linearize()``.

    ``converged`` is True only at a fixed point: a run of iterations in which no mean
    moved by ``tolerance`` and no belief precision changed by ``precision_tolerance``,
    long enough that every factor had its update in it (a whole cycle of a schedule;
    with dropout, until each factor was let through), every belief of full rank.
    Otherwise ``converged`` is False and ``reason`` says why (``max_iterations``
    reached, or beliefs still singular at a fixed point, naming the keys).

    Returns:
        A :class:`SolveResult`: means, marginal covariances (the GBP beliefs, in
        the tangent space at the means), per-iteration history, wall time, reason.

    Raises:
        ValueError: bad input (an empty graph, a graph key without an initial value or
            a value no factor touches, non-finite values, a constrained noise model, a
            schedule naming unknown factors or leaving some out), naming the key or
            factor; :class:`~gbp_gtsam.solvers.identifiability.UnidentifiableError` (a
            ``ValueError``) before iterating for variables no factor can ever inform
            (no prior on a component of relative factors, ...).
        GBPDivergenceError: the means went non-finite (names key and iteration;
            ``.partial`` holds the result up to the last finite iteration).
    """
    config = config or GBPConfig()
    t0 = time.perf_counter()
    if graph.size() == 0 or graph.nrFactors() == 0:
        raise ValueError("the graph has no factors: nothing to solve")
    variables, groups = analyse(graph, initial)
    _check_schedule(config.schedule, graph.size())
    if config.check_information:
        check_identifiable(graph, initial, variables, groups)
    suspects = check_jacobians(graph, initial, config.seed) if config.check_jacobians else []
    engine = _engine(variables, groups, config)
    history: list[IterationRecord] = []
    converged, reason = _iterate_to_fixed_point(engine, config, history, t0)
    if converged and config.relinearize == "never" and any(not g.linear for g in groups):
        reason = endings.never_relinearized(len(history), history[-1].error)
    if reason.startswith("fixed point after") and engine.deficient_keys():
        stalled = endings.cannot_start(engine, engine.deficient_keys(), config.check_information)
        if stalled is not None:
            reason = f"{reason.split(' with ')[0]}: {stalled}"
    if not converged and not reason.startswith("diverged"):
        reason += _diagnosis(history, suspects)
    elif not converged:
        reason += (
            "; try message damping or solve_gbp_lm (GBP inside a damped Gauss-Newton loop), "
            "or check the factors' Jacobians" + _diagnosis([], suspects)
        )
    # (a diverged run's beliefs may be non-finite: its covariances are, without warnings)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        engine.recentre()
        singular = tuple(int(k) for k in engine.deficient_keys())
        covs = engine.covariances()
    for k in singular:
        covs.pop(k, None)
    return SolveResult(
        values=restore_fixed_points(engine.values(), initial, variables.fixed),
        history=history,
        iterations=len(history),
        wall_time=time.perf_counter() - t0,
        converged=converged,
        solver="gbp",
        covariances=covs,
        reason=reason,
        singular_keys=singular,
    )


def _engine(variables: Variables, groups: list[FactorGroup], config: GBPConfig) -> GBPEngine:
    """The engine for ``config``'s options, seeded, recording which factors update."""
    engine = GBPEngine(
        variables,
        groups,
        EngineOptions(
            damping=config.damping,
            dropout=config.dropout,
            relinearize=config.relinearize,
            relinearize_threshold=config.relinearize_threshold,
            pivot_tolerance=config.pivot_tolerance,
            rank_tolerance=config.rank_tolerance,
        ),
        rng=np.random.default_rng(config.seed),
    )
    engine.track_updates = True
    return engine


def _iteration(
    engine: GBPEngine,
    config: GBPConfig,
    t: int,
    relinearize_all: bool,
    history: list[IterationRecord],
    t0: float,
) -> float:
    """Iteration ``t``, recorded in ``history``; returns the largest change of a mean. On
    divergence the error's ``partial`` is the result up to the last finite iteration."""
    masks = None if config.schedule is None else _schedule_masks(engine, config.schedule, t)
    try:
        # overflow is not warned about but found: divergence() reads the beliefs after
        with np.errstate(over="ignore", invalid="ignore"):
            change = engine.iterate(update=masks, relinearize_all=relinearize_all)
        assert change is not None  # (means=True: the largest change of a mean)
    except GBPDivergenceError as exc:
        exc.partial = SolveResult(
            values=engine.values(),
            history=history,
            iterations=t - 1,
            wall_time=time.perf_counter() - t0,
            converged=False,
            solver="gbp",
            reason=f"diverged at iteration {t}: {exc}",
        )
        raise
    err = engine.total_error() if config.track_error else float("nan")
    history.append(IterationRecord(t, err, change))
    return change


def _iterate_to_fixed_point(
    engine: GBPEngine, config: GBPConfig, history: list[IterationRecord], t0: float
) -> tuple[bool, str]:
    """Iterate until a fixed point (see :func:`solve_gbp`) or ``max_iterations``;
    returns ``(converged, reason)``."""
    window = [np.zeros(gs.g.size, dtype=bool) for gs in engine.groups]
    refresh_all = False
    for t in range(1, config.max_iterations + 1):
        change = _iteration(engine, config, t, refresh_all, history, t0)
        refresh_all = False
        diverging = endings.divergence(engine, history)
        if diverging is not None:
            return False, f"diverged at iteration {t}: {diverging}"
        if not (change < config.tolerance and engine.lam_change < config.precision_tolerance):
            for w in window:
                w[:] = False  # something moved: a new window starts
            continue
        for gi, upd in engine.last_update.items():
            window[gi] |= upd
        if not all(w.all() for w in window):
            continue  # still, but not every factor has had its update since
        # a lazily relinearized graph must also be at its own linearization point
        if config.relinearize == "threshold" and engine.staleness() > config.tolerance:
            refresh_all = True
            for w in window:
                w[:] = False
            continue
        bad = engine.deficient_keys()
        if bad:
            return False, (
                f"fixed point after {t} iterations with singular beliefs (no information in "
                f"some direction): {_key_list(bad)}"
            )
        return True, f"converged after {t} iterations"
    bad = engine.deficient_keys()
    reason = (
        f"max_iterations ({config.max_iterations}) reached without a fixed point "
        f"(last largest mean change {history[-1].max_change:.3g}, largest relative "
        f"precision change {engine.lam_change:.3g})"
    )
    if bad:
        reason += f"; beliefs still singular: {_key_list(bad)}"
    return False, reason


def _diagnosis(history: list[IterationRecord], suspects: list[Mismatch]) -> str:
    """What a failed solve's history suggests: a growing step, suspicious Jacobians."""
    out = ""
    steps = [h.max_change for h in history[-20:]]
    if len(steps) >= 10 and steps[-1] > 1e3 * max(min(steps), 1e-300) and steps[-1] > 1e3:
        out += (
            f"; the means are diverging (largest change {min(steps):.3g} -> {steps[-1]:.3g} "
            "over the last iterations): try damping, or check the factors' Jacobians"
        )
    if suspects:
        out += (
            "; factor(s) "
            + ", ".join(str(m.index) for m in suspects[:10])
            + " have Jacobians that disagree with finite differences of their errors"
        )
    return out


def _key_list(keys: list[int], limit: int = 10) -> str:
    names = ", ".join(key_name(k) for k in keys[:limit])
    return names + (f" and {len(keys) - limit} more" if len(keys) > limit else "")
