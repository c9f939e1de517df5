"""How a :func:`~gbp_gtsam.solvers.solve_gbp` run that is not converging ends, in words.

Two things a run must not report as a fixed point:

* **Divergence** (:func:`divergence`): belief precisions overflowing (an entry past
  :data:`OVERFLOW`, or not finite: before the next iteration's products overflow and
  numpy warns), or the largest mean change growing by :data:`GROWTH` over the last
  :data:`WINDOW` iterations to beyond :data:`GROWTH` (means running away). Either ends
  the run with a reason that starts with "diverged".
* **Messages that cannot start** (:func:`cannot_start`): a fixed point whose singular
  beliefs are singular because every factor on them has at least two uninformed
  variables. A factor sends a variable nothing until all its other variables are
  informed (it marginalises them out), so on such a graph local message passing stalls
  although the graph is identifiable (e.g. GTSAM's ``ImuFactorExample``: the bias has no
  prior and every ``ImuFactor`` joins it to two uninformed states). The reason names the
  uninformed variables, the blocking factors and the ways out.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import TYPE_CHECKING

import numpy as np

from gbp_gtsam.solvers.graph import key_name
from gbp_gtsam.solvers.result import IterationRecord

if TYPE_CHECKING:
    from gbp_gtsam.solvers.engine import GBPEngine

#: a belief entry beyond this is overflowing (the next Schur complements square it)
OVERFLOW = 1e150
#: means run away when the largest change grew by this factor over the window, past it
GROWTH = 1e3
#: iterations over which a growing mean change is judged
WINDOW = 20


def divergence(engine: GBPEngine, history: list[IterationRecord]) -> str | None:
    """Why the run is diverging (see the module docstring), or None."""
    for cl in engine.classes:
        if cl.var.size == 0:
            continue
        mag = np.abs(cl.bel).max(axis=0)
        bad = ~np.isfinite(mag) | (mag > OVERFLOW)
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            worst = float(np.nanmax(np.where(np.isfinite(mag), mag, np.inf)))
            return (
                f"the belief precisions are overflowing (largest entry {worst:.3g}, at "
                f"{key_name(int(engine.vars.keys[cl.var[j]]))} and {int(bad.sum())} more of "
                f"dimension {cl.d})"
            )
    steps = [h.max_change for h in history[-WINDOW:]]
    if len(steps) == WINDOW and steps[-1] > GROWTH * max(min(steps), 1e-300):
        if steps[-1] > GROWTH:
            return (
                f"the means are diverging (largest change {min(steps):.3g} -> {steps[-1]:.3g} "
                f"over the last {WINDOW} iterations)"
            )
    return None


def cannot_start(engine: GBPEngine, singular: list[int], identifiable: bool) -> str | None:
    """The reason for a fixed point with the beliefs of ``singular`` (keys) singular when
    every factor on them has two or more of them (local messages cannot start), else None.
    ``identifiable``: the identifiability check ran and passed (LM can solve it)."""
    index = engine.vars.index
    bad = np.zeros(len(engine.vars.dims), dtype=bool)
    bad[[index[k] for k in singular]] = True
    blocking: list[tuple[str, np.ndarray]] = []
    touched = np.zeros_like(bad)
    for gs in engine.groups:
        var = gs.g.var
        on_bad = bad[var]
        if var.shape[1] < 2 or not on_bad.any():
            continue
        hit = on_bad.any(axis=1)
        touched[var[hit].ravel()] |= bad[var[hit].ravel()]
        block = on_bad.sum(axis=1) >= 2
        if (hit & ~block).any():
            return None  # a factor could inform one of them: not this case
        blocking.extend((gs.g.label, row) for row in var[block])
    if not blocking or not touched[bad].all():
        return None
    counts = Counter(int(v) for _, row in blocking for v in row if bad[v])
    key_var, n = counts.most_common(1)[0]
    label, row = blocking[0]
    names = ", ".join(key_name(int(engine.vars.keys[v])) for v in row)
    best = key_name(int(engine.vars.keys[key_var]))
    uninformed = _keys(engine, np.flatnonzero(bad))
    solvable = "the graph is identifiable (LM solves it); " if identifiable else ""
    return (
        f"local messages cannot start: {int(bad.sum())} variables stay uninformed "
        f"({uninformed}): every factor on them joins two or more of them (e.g. {label} on "
        f"{names}), and a factor passes nothing to one variable until all its others are "
        f"informed; {solvable}ways out: a prior on {best} (in {n} of the "
        f"{len(blocking)} blocking factors), or solve_gbp_lm, whose damping informs every "
        "variable from the first iteration"
    )


def never_relinearized(iterations: int, error: float) -> str:
    """The reason of a converged ``relinearize="never"`` run."""
    shown = f"{error:.6g}" if math.isfinite(error) else "not tracked"
    return (
        f"converged after {iterations} iterations to the optimum of the graph linearised "
        f"once at the initial values (relinearize='never'), not of the nonlinear graph "
        f"(error at the result: {shown})"
    )


def _keys(engine: GBPEngine, ids: np.ndarray, limit: int = 10) -> str:
    names = [key_name(int(engine.vars.keys[v])) for v in ids[:limit]]
    more = f" and {ids.size - limit} more" if ids.size > limit else ""
    return ", ".join(names) + more


def budget_note(
    accepted: list[float],
    lam_floor: float,
    restarts: int,
    message_damping: float,
    unsettled: int,
    inner_iterations: int,
) -> str:
    """Why :func:`~gbp_gtsam.solvers.outer.solve_gbp_lm` ran out of a budget, in words
    (appended to its ``max_iterations`` / ``max_seconds`` / ``max_linearizations``
    reasons): how fast the error was still falling (``accepted``: the error at the start
    and after each accepted step), whether GBP diverged on the linearised systems
    (``restarts`` times; ``lam_floor`` > 0: below that λ, then held there) and whether
    the last ``unsettled`` linear solves ran out of their ``inner_iterations``. "" when
    there is nothing to say."""
    notes = []
    if len(accepted) >= 2 and accepted[-1] > 0:
        k = min(5, len(accepted) - 1)
        rate = 1.0 - (accepted[-1] / accepted[-1 - k]) ** (1.0 / k)
        notes.append(
            f"the error was falling {100 * rate:.2g} % per linearization over the last {k}"
        )
    if restarts:
        held = f", then λ held at {lam_floor:g} or above" if lam_floor > 0.0 else ""
        notes.append(
            f"GBP diverged on the linearised system {restarts} times (messages restarted "
            f"with message damping up to {message_damping:g}{held})"
        )
    if unsettled:
        notes.append(
            f"the last {unsettled} linear solves did not settle in {inner_iterations} GBP "
            "iterations (slow along weak directions: solve_lm, or raise max_iterations)"
        )
    return f" ({'; '.join(notes)})" if notes else ""
