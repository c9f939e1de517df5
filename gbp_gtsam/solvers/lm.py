"""Centralised Levenberg–Marquardt reference solve of a whole factor graph.

Two back ends give the same optimum:

* ``method="python"`` (default): the LM loop runs in Python on GTSAM's linear
  algebra: ``graph.linearize`` → add damping ``JacobianFactor`` s to a clone →
  sparse ``optimize()`` → ``Values.retract``. On CustomFactor graphs this is
  far faster than GTSAM's optimiser, which scales quadratically there (see
  ``docs/gtsam-notes.md``).
* ``method="gtsam"``: ``gtsam.LevenbergMarquardtOptimizer`` with matching
  parameters, history recorded through ``params.iterationHook``.

Every variable type GTSAM can linearise and retract (vectors, Point2/3, Rot2/3,
Pose2/3, ...) works, since all manifold handling stays inside GTSAM.

LM's damping makes every linear system solvable, which hides variables that
carry no information. After solving, :func:`solve_lm` therefore checks the
undamped system at the optimum and raises a ``ValueError`` naming the key.
"""

# long module: one LM loop with its two back ends and their shared stop rules; split, the Python
# and GTSAM loops would each need the damping, history and stop-rule helpers they share.

from __future__ import annotations

import math
import re
import time
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Literal, Protocol, SupportsFloat, SupportsIndex, SupportsInt

import gtsam
import numpy as np

from gbp_gtsam.factors.kind import FactorKind, kind_of, read_slot
from gbp_gtsam.solvers.graph import group_key
from gbp_gtsam.solvers.jacobian_check import check_jacobians
from gbp_gtsam.solvers.result import IterationRecord, SolveResult

_NEAR_VARIABLE = re.compile(r"near variable\s+(\d+)")
_MAX_KEYS_SHOWN = 10


@dataclass(frozen=True)
class LMConfig:
    """Settings of :func:`solve_lm`. Errors are GTSAM's ``sum 0.5 |e|^2_Σ`` (unitless)."""

    max_iterations: int = 100
    """Maximum number of outer iterations (each ends in an accepted step or a stop)."""

    stop: Literal["tight", "gtsam"] = "tight"
    """``"tight"``: the three tolerances below (a reference solve that pins the optimum);
    ``"gtsam"``: GTSAM's defaults in their place (relative and absolute error decrease
    1e-5, no step tolerance) and GTSAM's test of an accepted step's decrease, to stop
    where GTSAM's optimiser stops."""

    relative_tolerance: float = 1e-10
    """Stop when an accepted step lowers the error by at most this fraction of it."""

    absolute_tolerance: float = 1e-12
    """Stop when an accepted step lowers the error by at most this amount."""

    step_tolerance: float = 1e-9
    """... and (``"python"`` method) its largest tangent-space entry is at most this: a
    reference solve should not stop on a flat stretch of the cost while still moving."""

    lambda_initial: float = 1e-5
    """Initial damping λ (the damping adds ``λ·|δ|²`` to the linearised cost)."""

    lambda_factor: float = 10.0
    """λ is divided by this after an accepted step and multiplied by it after a rejected one."""

    lambda_max: float = 1e5
    """Stop (no decrease possible) once λ would exceed this (GTSAM's ``lambdaUpperBound``)."""

    lambda_min: float = 0.0
    """λ is never lowered below this (GTSAM's ``lambdaLowerBound``)."""

    method: Literal["python", "gtsam"] = "python"
    """``"python"``: LM loop in Python on GTSAM's linear solver; ``"gtsam"``: GTSAM's optimiser."""

    diagonal_damping: bool = False
    """Scale the damping of each tangent direction by the Hessian diagonal (clamped to
    ``[min_diagonal, max_diagonal]``), as GTSAM's ``diagonalDamping`` does, instead of ``λ·I``."""

    min_diagonal: float = 1e-6
    """Lower clamp of the Hessian diagonal used by ``diagonal_damping``."""

    max_diagonal: float = 1e32
    """Upper clamp of the Hessian diagonal used by ``diagonal_damping``."""

    extrapolate: bool = True
    """``"python"`` method: after an accepted step ``δ``, also try ``2δ, 4δ, …`` (up to
    64δ) while the error keeps decreasing (one error evaluation each). Gauss–Newton
    converges only linearly on large-residual problems (hinge factors pressed in); the
    doubling skips most of that geometric tail."""

    marginals: bool = True
    """Give the result a lazy ``covariance_fn`` (``gtsam.Marginals``, built on first use)."""

    check_information: bool = True
    """After solving, raise ``ValueError`` if a variable has no (or too little) information,
    i.e. the undamped system at the optimum is singular. Variables in ``initial`` that no
    factor touches are rejected before solving."""

    check_jacobians: bool = True
    """Before solving, compare user-written factors' Jacobians with a finite difference
    (:mod:`~gbp_gtsam.solvers.jacobian_check`; warns, and a failed solve's ``reason`` names
    the suspects)."""

    ordering: gtsam.Ordering | None = None
    """Elimination ordering of the linear solves; ``None`` = COLAMD, computed once."""

    verbose: bool = False
    """Print one line per iteration."""

    native_iterations: bool = True
    """``"python"`` method, ``stop="gtsam"``, on a graph without any ``CustomFactor``
    (GTSAM's own factors only): each iteration is GTSAM's
    ``LevenbergMarquardtOptimizer.iterate()`` (linearise, λ search, retract, all in
    C++; no ``extrapolate``), the stop rule applied after it in Python; an iteration in
    which GTSAM's search finds no decrease is redone by the Python search (its
    Gauss–Newton test and named endings decide). The tight rule keeps the Python loop:
    its extrapolation is what reaches the step tolerance on slowly converging graphs
    (sphere2500: 76 iterations, against 100 unconverged with GTSAM's iterations); so
    does ``diagonal_damping`` with other clamps than GTSAM's fixed 1e-6 and 1e32.
    ``False``: the Python loop on every graph."""

    batched_kinds: bool = True
    """``"python"`` method: linearise and evaluate factors made from a
    :class:`~gbp_gtsam.factors.FactorKind` with the kind's batched kernel (the same math
    as their ``CustomFactor``; tests prove they agree) instead of one Python callback per
    factor; other factors go through GTSAM."""

    def __post_init__(self) -> None:
        if self.stop not in ("tight", "gtsam"):
            raise ValueError(f"stop must be 'tight' or 'gtsam', got {self.stop!r}")
        if self.method not in ("python", "gtsam"):
            raise ValueError(f"method must be 'python' or 'gtsam', got {self.method!r}")
        if isinstance(self.max_iterations, bool) or not isinstance(self.max_iterations, int):
            raise ValueError(f"max_iterations must be an integer >= 1, got {self.max_iterations!r}")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations must be >= 1, got {self.max_iterations}")
        if not self.lambda_factor > 1.0:
            raise ValueError(f"lambda_factor must be > 1, got {self.lambda_factor}")
        if not 0.0 <= self.lambda_min <= self.lambda_initial <= self.lambda_max:
            raise ValueError(
                "need 0 <= lambda_min <= lambda_initial <= lambda_max, got "
                f"{self.lambda_min}, {self.lambda_initial}, {self.lambda_max}"
            )
        if not self.lambda_initial > 0.0:
            raise ValueError(
                f"lambda_initial must be > 0 (λ is scaled by lambda_factor), got "
                f"{self.lambda_initial}"
            )
        for name in ("relative_tolerance", "absolute_tolerance", "step_tolerance"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if not 0.0 < self.min_diagonal <= self.max_diagonal:
            raise ValueError("need 0 < min_diagonal <= max_diagonal")


# -- key helpers ---------------------------------------------------------------------------


def _fmt(key: int) -> str:
    return gtsam.DefaultKeyFormatter(int(key))


def _fmt_keys(keys: Iterable[int]) -> str:
    keys = list(keys)
    shown = ", ".join(_fmt(k) for k in keys[:_MAX_KEYS_SHOWN])
    if len(keys) > _MAX_KEYS_SHOWN:
        shown += f", ... ({len(keys)} in all)"
    return shown


def _graph_keys(graph: gtsam.NonlinearFactorGraph) -> list[int]:
    # keyVector(), not keys(): iterating the temporary KeySet segfaults (docs/gtsam-notes.md).
    return sorted(int(k) for k in graph.keyVector())


def _nonfinite_keys(values: gtsam.Values, keys: Iterable[int]) -> list[int]:
    """Keys whose value is not finite (NaN/inf propagate through ``localCoordinates``)."""
    local = values.localCoordinates(values)
    if np.all(np.isfinite(local.vector())):  # one C++ call; the per-key walk only on failure
        return []
    return [k for k in keys if not np.all(np.isfinite(local.at(k)))]


def _check_inputs(
    graph: gtsam.NonlinearFactorGraph, initial: gtsam.Values, config: LMConfig
) -> tuple[list[int], float]:
    """Validate the problem; return the graph's keys (sorted) and the initial error."""
    if not isinstance(graph, gtsam.NonlinearFactorGraph):
        raise TypeError(f"graph must be a gtsam.NonlinearFactorGraph, got {type(graph).__name__}")
    if not isinstance(initial, gtsam.Values):
        raise TypeError(f"initial must be a gtsam.Values, got {type(initial).__name__}")
    if graph.nrFactors() == 0:
        raise ValueError("the graph has no factors: nothing to solve")
    keys = _graph_keys(graph)
    have = {int(k) for k in initial.keys()}
    missing = [k for k in keys if k not in have]
    if missing:
        raise ValueError(f"initial values are missing graph key(s) {_fmt_keys(missing)}")
    bad = _nonfinite_keys(initial, sorted(have))
    if bad:
        raise ValueError(f"initial value of key(s) {_fmt_keys(bad)} is not finite")
    if config.check_information:
        unused = sorted(have - set(keys))
        if unused:
            raise ValueError(
                f"key(s) {_fmt_keys(unused)} in initial values have no factor, hence no "
                "information (remove them or pass check_information=False)"
            )
    error = graph.error(initial)
    if not math.isfinite(error):
        culprits = []
        for i in range(graph.size()):
            factor = graph.at(i)
            if factor is not None and not math.isfinite(factor.error(initial)):
                culprits.append(f"#{i} on {_fmt_keys(factor.keys())}")
        raise ValueError(
            f"graph error at the initial values is {error}; non-finite factor(s): "
            + "; ".join(culprits[:_MAX_KEYS_SHOWN])
        )
    return keys, error


# -- linear-system helpers -----------------------------------------------------------------


def _hessian_diagonal(
    lin: gtsam.GaussianFactorGraph, keys: list[int], dims: dict[int, int]
) -> dict[int, np.ndarray]:
    """Diagonal of ``AᵀA`` per key (``(d,)`` each) from the sparse whitened Jacobian.

    GTSAM's ``sparseJacobian_()`` keeps only entries with ``|a| > 1e-12`` (NaN dropped
    too), so smaller whitened entries count as zero here.
    """
    # sparseJacobian_(): (3, nnz) rows i, j, value; 1-based; columns in sorted key
    # order, the right-hand side b as the last column.
    triplets = np.asarray(lin.sparseJacobian_())
    total = sum(dims[k] for k in keys)
    cols = triplets[1].astype(np.int64) - 1
    keep = cols < total
    diag = np.bincount(cols[keep], weights=triplets[2][keep] ** 2, minlength=total)
    out: dict[int, np.ndarray] = {}
    offset = 0
    for k in keys:
        out[k] = diag[offset : offset + dims[k]]
        offset += dims[k]
    return out


def _nonfinite_columns(
    lin: gtsam.GaussianFactorGraph, keys: list[int], dims: dict[int, int]
) -> str | None:
    """Formatted keys whose whitened Jacobian blocks hold NaN/inf (None if all finite).

    Walks the factors in Python (only called after a failed solve): the sparse
    triplets of ``sparseJacobian_()`` silently drop NaN entries.
    """
    bad: set[int] = set()
    rhs_bad = False
    for i in range(lin.size()):
        factor = lin.at(i)
        if factor is None:
            continue
        a, b = factor.jacobian()
        rhs_bad = rhs_bad or not np.all(np.isfinite(b))
        offset = 0
        for k in factor.keys():
            d = dims[int(k)]
            if not np.all(np.isfinite(a[:, offset : offset + d])):
                bad.add(int(k))
            offset += d
    if bad:
        return _fmt_keys(sorted(bad))
    return "none (the error vector itself)" if rhs_bad else None


def _near_variable(exc: RuntimeError) -> str:
    match = _NEAR_VARIABLE.search(str(exc))
    return _fmt(int(match.group(1))) if match else "unknown"


def _check_information(
    graph: gtsam.NonlinearFactorGraph,
    values: gtsam.Values,
    keys: list[int],
    dims: dict[int, int],
    lin: gtsam.GaussianFactorGraph | None = None,
) -> None:
    """Raise ``ValueError`` naming a key if the undamped system at ``values`` is singular.

    The test is GTSAM's sparse elimination of the undamped system (scale-free: a prior of
    σ = 1e15 still informs its variable); only when it fails are the variables without
    any information found and named, from the exact Hessian diagonal.
    """
    if lin is None:
        lin = graph.linearize(values)
    try:
        lin.optimize()
        return
    except RuntimeError as exc:
        failure = exc
    diag = _exact_hessian_diagonal(lin, keys, dims)
    empty = [k for k in keys if np.any(diag[k] == 0.0)]
    if empty:
        detail = ", ".join(
            f"{_fmt(k)} (tangent dims {np.flatnonzero(diag[k] == 0.0).tolist()})"
            for k in empty[:_MAX_KEYS_SHOWN]
        )
        raise ValueError(
            f"variable(s) with no information at the optimum: {detail} (no factor's Jacobian "
            "touches them); LM's damping hid this, the undamped system is singular"
        ) from failure
    raise ValueError(
        f"the undamped linear system at the optimum is singular near variable "
        f"{_near_variable(failure)}: a variable (or a gauge direction) has no information"
    ) from failure


def _exact_hessian_diagonal(
    lin: gtsam.GaussianFactorGraph, keys: list[int], dims: dict[int, int]
) -> dict[int, np.ndarray]:
    """Diagonal of ``AᵀA`` per key from every factor's dense whitened Jacobian (no
    threshold: :func:`_hessian_diagonal` drops entries ``|a| <= 1e-12``)."""
    out = {k: np.zeros(dims[k]) for k in keys}
    for i in range(lin.size()):
        factor = lin.at(i)
        if factor is None:
            continue
        a, _ = factor.jacobian()
        offset = 0
        for k in factor.keys():
            d = dims[int(k)]
            if int(k) in out:
                out[int(k)] += np.sum(a[:, offset : offset + d] ** 2, axis=0)
            offset += d
    return out


class _LazyMarginals:
    """``covariance_fn`` of a result: builds ``gtsam.Marginals`` on first use."""

    def __init__(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values) -> None:
        self._graph = gtsam.NonlinearFactorGraph(graph)
        self._values = values
        self._marginals: gtsam.Marginals | None = None

    def __call__(self, key: int) -> np.ndarray:
        """Marginal covariance ``(d, d)`` of ``key`` in the tangent space at the optimum."""
        if self._marginals is None:
            try:
                self._marginals = gtsam.Marginals(self._graph, self._values)
            except RuntimeError as exc:
                raise ValueError(
                    f"marginals failed near variable {_near_variable(exc)}: the system at the "
                    "optimum is singular (a variable has no information)"
                ) from exc
        try:
            return np.asarray(self._marginals.marginalCovariance(int(key)))
        except RuntimeError as exc:
            raise ValueError(f"no marginal covariance for key {_fmt(key)}: {exc}") from exc


# -- the two back ends ---------------------------------------------------------------------


def _negligible(decrease: float, error: float, config: LMConfig) -> bool:
    """Whether a decrease of the error (achieved or predicted) is within the tolerances:
    at most ``relative_tolerance · error``, or at most ``absolute_tolerance`` *and* less than
    half the error. (GTSAM's rule has no second condition: a problem whose whole cost is
    below the absolute tolerance, e.g. a σ = 1e15 prior, never moved from its start.)"""
    if decrease <= config.relative_tolerance * error:
        return True
    return decrease <= config.absolute_tolerance and decrease < 0.5 * error


def _converged(before: float, after: float, config: LMConfig) -> bool:
    """Stop when the decrease of an accepted step is negligible (:func:`_negligible`);
    ``stop="gtsam"``: by GTSAM's own rule (a decrease at most the relative or the absolute
    tolerance), so that the solve stops where GTSAM's optimiser does (the noise-free SFM
    examples: after 4 iterations at 1e-17, not 6 at 1e-27)."""
    if after <= 0.0:
        return True
    if config.stop == "gtsam":
        decrease = before - after
        tolerance = max(config.absolute_tolerance, config.relative_tolerance * before)
        return decrease <= tolerance
    return _negligible(before - after, before, config)


def _damping_graph(
    keys: list[int],
    dims: dict[int, int],
    lam: float,
    config: LMConfig,
    hdiag: dict[int, np.ndarray] | None,
) -> gtsam.GaussianFactorGraph:
    """One ``JacobianFactor`` ``||sqrt(λ D) δ_k||²`` per key (``D = I`` or clamped diag)."""
    damping = gtsam.GaussianFactorGraph()
    root = math.sqrt(lam)
    parts: dict[int, tuple[np.ndarray, np.ndarray, gtsam.noiseModel.Unit]] = {}
    for k in keys:
        d = dims[k]
        if d not in parts:
            parts[d] = (np.eye(d) * root, np.zeros(d), gtsam.noiseModel.Unit.Create(d))
        a, b, unit = parts[d]
        if hdiag is not None:
            a = np.diag(np.sqrt(lam * np.clip(hdiag[k], config.min_diagonal, config.max_diagonal)))
        damping.add(gtsam.JacobianFactor(k, a, b, unit))
    return damping


_Params = dict[str, np.ndarray]


class _BatchedGraph:
    """``linearize``/``error`` of a graph with its kind factors evaluated in batches.

    Kind factors of one kind (and hyperparameters) are stacked once; each
    ``linearize`` evaluates them with :meth:`FactorKind.whitened` and hands GTSAM
    one ``JacobianFactor`` per instance (unit noise: already whitened). Kinds of more
    than three variables, and every other factor, go through GTSAM as they are.
    """

    def __init__(self, graph: gtsam.NonlinearFactorGraph) -> None:
        #: whether any factor is a ``CustomFactor`` (a kind's or a user's own)
        self.custom = False
        #: group key -> (kind, keys of each factor, params of each factor)
        buckets: dict[tuple[object, ...], tuple[FactorKind, list[list[int]], list[_Params]]] = {}
        rest: list[gtsam.NonlinearFactor] = []
        custom = gtsam.CustomFactor
        for i in range(graph.size()):
            f = graph.at(i)
            if f is None:
                continue
            if not isinstance(f, custom):  # GTSAM's own factors: no probe needed
                rest.append(f)
                continue
            self.custom = True
            found = kind_of(f)
            if found is None or len(found[0].dims) > 3:
                rest.append(f)
                continue
            kind, params = found
            bkey = group_key(kind)
            buckets.setdefault(bkey, (kind, [], []))
            buckets[bkey][1].append([int(k) for k in f.keys()])
            buckets[bkey][2].append(params)
        if buckets:
            self.rest = gtsam.NonlinearFactorGraph()
            for f in rest:
                self.rest.add(f)
        else:  # nothing batched: the graph itself (no copy of its factors)
            self.rest = graph
        self.groups: list[tuple[FactorKind, np.ndarray, _Params]] = []
        for kind, keys, plist in buckets.values():
            params = {n: np.stack([np.asarray(p[n]) for p in plist]) for n in kind.param_shapes}
            self.groups.append((kind, np.asarray(keys, dtype=np.uint64), params))  # GTSAM keys
        self.unit: dict[int, gtsam.noiseModel.Unit] = {}

    def _xs(self, values: gtsam.Values, kind: FactorKind, keys: np.ndarray) -> list[np.ndarray]:
        """Per slot, the values of ``keys[:, s]``: vectors ``(B, d)``, Lie groups
        ``(B, *shape)`` (:mod:`gbp_gtsam.lie`)."""
        cache: dict[tuple[int, str], np.ndarray] = {}
        out = []
        for s, (space, d) in enumerate(zip(kind.spaces, kind.dims, strict=True)):
            col = []
            for k in keys[:, s]:
                k = int(k)
                if (k, space) not in cache:
                    cache[(k, space)] = read_slot(values, k, space, d)[0]
                col.append(cache[(k, space)])
            out.append(np.stack(col))
        return out

    def linearize(self, values: gtsam.Values) -> gtsam.GaussianFactorGraph:
        lin = self.rest.linearize(values)
        for kind, keys, params in self.groups:
            A, b, _ = kind.whitened(self._xs(values, kind, keys), params)
            m = b.shape[1]
            unit = self.unit.setdefault(m, gtsam.noiseModel.Unit.Create(m))
            a = keys.shape[1]
            for r in range(keys.shape[0]):
                k = keys[r]
                if a == 1:
                    jf = gtsam.JacobianFactor(int(k[0]), A[0][r], b[r], unit)
                elif a == 2:
                    jf = gtsam.JacobianFactor(int(k[0]), A[0][r], int(k[1]), A[1][r], b[r], unit)
                else:
                    jf = gtsam.JacobianFactor(
                        int(k[0]), A[0][r], int(k[1]), A[1][r], int(k[2]), A[2][r], b[r], unit
                    )
                lin.add(jf)
        return lin

    def error(self, values: gtsam.Values) -> float:
        total = self.rest.error(values)
        for kind, keys, params in self.groups:
            total += float(kind.errors(self._xs(values, kind, keys), params).sum())
        return float(total)


def _extrapolate(
    graph: _Objective,
    values: gtsam.Values,
    delta: gtsam.VectorValues,
    new_values: gtsam.Values,
    new_error: float,
) -> tuple[gtsam.Values, float, float]:
    """After an accepted step ``δ``: try ``2δ, 4δ, …`` while the error keeps decreasing.

    Gauss–Newton converges only linearly on a large-residual problem (a hinge factor
    pressed into, ``e`` of the order of ``σ``): every step is a fixed fraction of the
    previous one, along nearly the same direction. Doubling the accepted step while it
    pays costs one error evaluation per try and skips most of that geometric tail.
    Returns the best values, their error and the scale of ``δ`` taken.
    """
    scale = 1.0
    while scale < 64.0:
        trial = values.retract(delta.scale(2.0 * scale))
        err = graph.error(trial)
        if not (math.isfinite(err) and err < new_error):
            break
        new_values, new_error, scale = trial, err, 2.0 * scale
    return new_values, new_error, scale


class _Objective(Protocol):
    """What the LM loop needs of a graph: a ``NonlinearFactorGraph`` or :class:`_BatchedGraph`."""

    def linearize(self, values: gtsam.Values, /) -> gtsam.GaussianFactorGraph: ...

    def error(self, values: gtsam.Values, /) -> float: ...


@dataclass
class _Damping:
    """The damping ``λ`` and what the damped solves reuse from one iteration to the next."""

    lam: float
    ordering: gtsam.Ordering | None
    cache: dict[float, gtsam.GaussianFactorGraph] = field(default_factory=dict)


@dataclass(frozen=True)
class _Outcome:
    """How the search for ``λ`` at one linearisation ended.

    ``accepted``: ``values``/``error`` are the new point and ``step`` its tangent vector;
    else ``step`` is the last rejected one. ``reason`` (when not None) says why the solve
    stops, ``converged`` whether that is convergence.
    """

    accepted: bool
    step: np.ndarray
    values: gtsam.Values | None = None
    error: float = math.nan
    converged: bool = False
    reason: str | None = None


def _solve_python(
    graph: gtsam.NonlinearFactorGraph,
    initial: gtsam.Values,
    config: LMConfig,
    keys: list[int],
    dims: dict[int, int],
    initial_error: float,
) -> tuple[
    gtsam.Values, list[IterationRecord], int, bool, gtsam.GaussianFactorGraph | None, str
]:
    """The Python-driven LM loop. Returns values, history, iterations, converged, lin and
    how it ended in words."""
    batched = _BatchedGraph(graph) if config.batched_kinds or config.native_iterations else None
    # (GTSAM's parameters have no setter for the diagonal clamps: other clamps keep ours)
    clamps = (config.min_diagonal, config.max_diagonal) == (1e-6, 1e32)
    native = config.native_iterations and config.stop == "gtsam"
    native = native and (clamps or not config.diagonal_damping)
    if native and batched is not None and not batched.custom:
        return _solve_native(graph, initial, config, keys, dims, initial_error)
    objective: _Objective = batched if batched is not None and config.batched_kinds else graph
    values = gtsam.Values(initial)
    error = initial_error
    zero = values.zeroVectors()
    damping = _Damping(config.lambda_initial, config.ordering)
    history: list[IterationRecord] = []
    converged = False
    reason = f"max_iterations ({config.max_iterations}) reached"
    iterations = 0
    lin: gtsam.GaussianFactorGraph | None = None  # linearisation at `values`, if current
    for iteration in range(1, config.max_iterations + 1):
        if error <= 0.0:
            converged, reason = True, "converged: zero error"
            break
        iterations = iteration
        lin = objective.linearize(values)
        out = _search_lambda(
            objective, lin, values, error, zero, damping, keys, dims, config, iteration
        )
        converged = converged or out.converged
        reason = out.reason if out.reason is not None else reason
        if config.verbose:
            status = "accepted" if out.accepted else "stopped"
            shown = out.error if out.accepted else error
            print(
                f"[lm] iteration {iteration:3d}  error {shown:.6e}  λ {damping.lam:.1e}  "
                f"max|δ| {np.max(np.abs(out.step), initial=0.0):.3e}  {status}"
            )
        if not out.accepted or out.values is None:
            break
        max_change = float(np.max(np.abs(out.step), initial=0.0))
        history.append(IterationRecord(iteration, float(out.error), max_change))
        done = _converged(error, out.error, config) and max_change <= config.step_tolerance
        values, error, lin = out.values, out.error, None
        damping.lam = max(damping.lam / config.lambda_factor, config.lambda_min)
        if done:
            converged = True
            reason = f"converged after {iteration} iterations"
            break
    return values, history, iterations, converged, lin, reason


def _search_lambda(
    objective: _Objective,
    lin: gtsam.GaussianFactorGraph,
    values: gtsam.Values,
    error: float,
    zero: gtsam.VectorValues,
    damping: _Damping,
    keys: list[int],
    dims: dict[int, int],
    config: LMConfig,
    iteration: int,
) -> _Outcome:
    """Raise ``λ`` (``damping.lam``, updated in place) until a damped step decreases the
    error, the model or a rejected step says the error cannot decrease (converged), or
    ``λ`` passes ``config.lambda_max``."""
    hdiag = _hessian_diagonal(lin, keys, dims) if config.diagonal_damping else None
    model_error = lin.error(zero)
    while True:
        delta = _damped_solve(lin, hdiag, damping, keys, dims, config, iteration)
        if delta is None:  # singular: λ was raised, solve again
            continue
        step = delta.vector()
        new_values = values.retract(delta)
        new_error = objective.error(new_values)
        predicted = model_error - lin.error(delta)
        if math.isfinite(new_error) and new_error < error:
            if config.extrapolate:
                new_values, new_error, scale = _extrapolate(
                    objective, values, delta, new_values, new_error
                )
                step = step * scale
            return _Outcome(True, step, new_values, new_error)
        tol = max(config.absolute_tolerance, config.relative_tolerance * error)
        if _negligible(predicted, error, config):
            # the damped model promises no further decrease; when the damping dwarfs a
            # tiny Hessian (σ = 1e15: information 1e-30) that says nothing, so the
            # undamped (Gauss–Newton) step decides
            gn = _gauss_newton_step(lin, damping.ordering, objective, values, error, zero, config)
            if gn is None:
                return _Outcome(
                    False,
                    step,
                    converged=True,
                    reason="converged: the linearised model predicts no further decrease",
                )
            delta, new_values, new_error = gn
            return _Outcome(True, delta.vector(), new_values, new_error)
        if math.isfinite(new_error) and new_error - error <= tol:
            # the rejected step changed the error by no more than the tolerance
            # (rounding at the optimum, or a kink): larger λ cannot gain more than
            # that either (GTSAM's rule: stop searching λ when |Δerror| is that small)
            return _Outcome(
                False,
                step,
                converged=True,
                reason="converged: a rejected step changed the error within the tolerance",
            )
        # a λ far below its initial value damps nothing: restart the increase from
        # there instead of climbing back one factor per rejected solve
        damping.lam = max(damping.lam, config.lambda_initial) * config.lambda_factor
        if damping.lam > config.lambda_max:  # no decrease found even with the heaviest damping
            return _Outcome(
                False,
                step,
                reason=(
                    f"no step decreased the error, even at λ = {config.lambda_max:g}, though "
                    "the linearised model predicted a decrease: a factor's Jacobian may not "
                    "be the derivative of its error (gbp_gtsam.testing.assert_jacobians_match "
                    "checks a kind's)"
                ),
            )


def _damped_solve(
    lin: gtsam.GaussianFactorGraph,
    hdiag: dict[int, np.ndarray] | None,
    damping: _Damping,
    keys: list[int],
    dims: dict[int, int],
    config: LMConfig,
    iteration: int,
) -> gtsam.VectorValues | None:
    """The step of ``lin`` damped by ``damping.lam``, or None when that system is singular
    (``damping.lam`` is then raised by ``config.lambda_factor``).

    Raises:
        ValueError: the linearisation or the step is not finite (naming the keys), or the
            system stays singular up to ``config.lambda_max``.
    """
    damped = lin.clone()
    if hdiag is not None:
        damped.push_back(_damping_graph(keys, dims, damping.lam, config, hdiag))
    else:  # λ often returns to an earlier value: reuse its damping factors
        if damping.lam not in damping.cache:
            damping.cache[damping.lam] = _damping_graph(keys, dims, damping.lam, config, None)
        damped.push_back(damping.cache[damping.lam])
    if damping.ordering is None:
        damping.ordering = gtsam.Ordering.ColamdGaussianFactorGraph(damped)
    try:
        delta = damped.optimize(damping.ordering)
    except RuntimeError as exc:  # GTSAM's "Indeterminate linear system"
        bad = _nonfinite_columns(lin, keys, dims)
        if bad is not None:
            raise ValueError(
                f"LM linearisation went non-finite at iteration {iteration} for key(s) {bad}"
            ) from exc
        damping.lam *= config.lambda_factor  # still too ill-conditioned: damp harder
        if damping.lam > config.lambda_max:
            raise ValueError(
                f"damped linear system singular near variable {_near_variable(exc)} "
                f"at iteration {iteration} even at λ = {config.lambda_max:g}"
            ) from exc
        return None
    if not np.all(np.isfinite(delta.vector())):
        nonfinite = [k for k in keys if not np.all(np.isfinite(delta.at(k)))]
        raise ValueError(
            f"LM step went non-finite at iteration {iteration} for key(s) "
            f"{_fmt_keys(nonfinite)} (λ = {damping.lam:g})"
        )
    return delta


def _gauss_newton_step(
    lin: gtsam.GaussianFactorGraph,
    ordering: gtsam.Ordering | None,
    objective: _Objective,
    values: gtsam.Values,
    error: float,
    zero: gtsam.VectorValues,
    config: LMConfig,
) -> tuple[gtsam.VectorValues, gtsam.Values, float] | None:
    """The undamped step, if it is not negligible and decreases the error: ``(delta,
    values, error)``; else None (also when the undamped system is singular)."""
    try:
        delta = lin.optimize(ordering) if ordering is not None else lin.optimize()
    except RuntimeError:
        return None
    step = delta.vector()
    if not np.all(np.isfinite(step)):
        return None
    predicted = lin.error(zero) - lin.error(delta)
    if _negligible(predicted, error, config):
        return None
    new_values = values.retract(delta)
    new_error = objective.error(new_values)
    if not (math.isfinite(new_error) and new_error < error):
        return None
    return delta, new_values, new_error


def _gtsam_params(config: LMConfig, lam: float) -> gtsam.LevenbergMarquardtParams:
    """GTSAM's LM parameters matching ``config``, starting at damping ``lam``."""
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(config.max_iterations)
    params.setRelativeErrorTol(config.relative_tolerance)
    params.setAbsoluteErrorTol(config.absolute_tolerance)
    params.setErrorTol(0.0)
    params.setlambdaInitial(lam)
    params.setlambdaFactor(config.lambda_factor)
    params.setlambdaUpperBound(config.lambda_max)
    params.setlambdaLowerBound(config.lambda_min)
    params.setDiagonalDamping(config.diagonal_damping)
    if config.ordering is not None:
        params.setOrdering(config.ordering)
    return params


def _native_step(
    optimizer: gtsam.LevenbergMarquardtOptimizer, values: gtsam.Values, error: float
) -> tuple[gtsam.Values, float, np.ndarray] | None:
    """One ``iterate()`` of GTSAM's optimiser (linearise, λ search, retract, in C++) from
    ``values`` (its state): the new values, error and tangent step if it lowered the error,
    else None (its search found no decrease, or its linear solve failed)."""
    try:
        optimizer.iterate()
    except RuntimeError:  # e.g. "Indeterminate linear system": the Python search names it
        return None
    new_error = float(optimizer.error())
    if not (math.isfinite(new_error) and new_error < error):
        return None
    # values() is a view into the optimiser's state that the next iterate() frees: copy
    new_values = gtsam.Values(optimizer.values())
    return new_values, new_error, values.localCoordinates(new_values).vector()


def _solve_native(
    graph: gtsam.NonlinearFactorGraph,
    initial: gtsam.Values,
    config: LMConfig,
    keys: list[int],
    dims: dict[int, int],
    initial_error: float,
) -> tuple[
    gtsam.Values, list[IterationRecord], int, bool, gtsam.GaussianFactorGraph | None, str
]:
    """:func:`_solve_python`'s loop with each iteration done by GTSAM's ``iterate()``
    (graphs of GTSAM's own factors: nothing of ours to evaluate). The stop rule is this
    config's; an iteration GTSAM cannot improve on is redone by :func:`_search_lambda`,
    whose endings (or accepted step) decide, the optimiser restarted after such a step."""
    optimizer = gtsam.LevenbergMarquardtOptimizer(
        graph, initial, _gtsam_params(config, config.lambda_initial)
    )
    values, error = gtsam.Values(initial), initial_error
    history: list[IterationRecord] = []
    converged, iterations = False, 0
    reason = f"max_iterations ({config.max_iterations}) reached"
    lin: gtsam.GaussianFactorGraph | None = None
    for iteration in range(1, config.max_iterations + 1):
        if error <= 0.0:
            converged, reason = True, "converged: zero error"
            break
        iterations = iteration
        step = _native_step(optimizer, values, error)
        if step is None:  # the Python search decides at `values`
            lin = graph.linearize(values)
            damping = _Damping(config.lambda_initial, config.ordering)
            zero = values.zeroVectors()
            out = _search_lambda(
                graph, lin, values, error, zero, damping, keys, dims, config, iteration
            )
            if out.reason is not None:
                converged, reason = out.converged, out.reason
            if not out.accepted or out.values is None:
                break
            step = (out.values, out.error, out.step)
            optimizer = gtsam.LevenbergMarquardtOptimizer(
                graph, out.values, _gtsam_params(config, damping.lam)
            )
        new_values, new_error, delta = step
        max_change = float(np.max(np.abs(delta), initial=0.0))
        if config.verbose:
            print(
                f"[lm] iteration {iteration:3d}  error {new_error:.6e}  "
                f"max|δ| {max_change:.3e}  accepted (GTSAM iterate)"
            )
        history.append(IterationRecord(iteration, new_error, max_change))
        done = _converged(error, new_error, config) and max_change <= config.step_tolerance
        values, error, lin = new_values, new_error, None
        if done:
            converged, reason = True, f"converged after {iteration} iterations"
            break
    return values, history, iterations, converged, lin, reason


@dataclass
class _HookState:
    """What :func:`_solve_gtsam`'s iteration hook keeps between calls."""

    previous: gtsam.Values
    optimizer: gtsam.LevenbergMarquardtOptimizer | None = None
    last: tuple[float, float] | None = None  # (error before, error after) the last iterate


def _solve_gtsam(
    graph: gtsam.NonlinearFactorGraph, initial: gtsam.Values, config: LMConfig
) -> tuple[gtsam.Values, list[IterationRecord], int, bool]:
    """GTSAM's ``LevenbergMarquardtOptimizer`` with the same settings."""
    params = _gtsam_params(config, config.lambda_initial)
    history: list[IterationRecord] = []
    state = _HookState(previous=gtsam.Values(initial))

    def hook(
        iteration: SupportsInt | SupportsIndex,
        error_before: SupportsFloat | SupportsIndex,
        error_after: SupportsFloat | SupportsIndex,
    ) -> None:
        # Called after each iterate(); the optimiser already holds the new values.
        # values() is a view into the optimiser's state, which the next iterate()
        # frees: copy it, or a later read segfaults.
        before, after = float(error_before), float(error_after)
        state.last = (before, after)
        if after < before and state.optimizer is not None:
            current = gtsam.Values(state.optimizer.values())
            change = state.previous.localCoordinates(current).vector()
            history.append(
                IterationRecord(
                    int(iteration), float(after), float(np.max(np.abs(change), initial=0.0))
                )
            )
            state.previous = current
        if config.verbose:
            print(f"[gtsam-lm] iteration {int(iteration):3d}  error {after:.6e}")

    params.iterationHook = hook
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, initial, params)
    state.optimizer = optimizer
    values = gtsam.Values(optimizer.optimize())
    iterations = int(optimizer.iterations())
    if state.last is None:
        converged = graph.error(initial) <= 0.0
    else:
        before, after = state.last
        decrease = before - after
        converged = (  # GTSAM's own rule
            after >= before
            or after <= 0.0
            or decrease <= config.absolute_tolerance
            or decrease <= config.relative_tolerance * before
        )
    return values, history, iterations, converged


# -- public entry point --------------------------------------------------------------------


def solve_lm(
    graph: gtsam.NonlinearFactorGraph,
    initial: gtsam.Values,
    config: LMConfig | None = None,
) -> SolveResult:
    """Minimise ``graph.error`` from ``initial`` with Levenberg–Marquardt.

    Args:
        graph: the whole factor graph (any GTSAM factors, CustomFactor included).
        initial: a value for every key of ``graph`` (any GTSAM type).
        config: settings; defaults to :class:`LMConfig` ``()``.

    Returns:
        A :class:`SolveResult` with the optimum, one :class:`IterationRecord` per
        accepted step (``max_change``: largest tangent-space entry of the step),
        ``wall_time`` in seconds (optimisation only, without checks or marginals),
        ``solver`` ``"lm"`` or ``"gtsam-lm"``, and, if ``config.marginals``, a lazy
        ``covariance_fn`` (``(d, d)`` marginal covariance per key).

    Raises:
        ValueError: naming the key, if a graph key is missing from ``initial``, an
            initial value is not finite, the step goes non-finite (with the iteration),
            or (``check_information``) a variable has no information.
    """
    config = LMConfig() if config is None else config
    if config.stop == "gtsam":  # GTSAM's LevenbergMarquardtParams defaults
        config = replace(
            config, relative_tolerance=1e-5, absolute_tolerance=1e-5, step_tolerance=1e300
        )
    keys, initial_error = _check_inputs(graph, initial, config)
    suspects = check_jacobians(graph, initial) if config.check_jacobians else []
    dims = {int(k): int(d) for k, d in initial.dims().items()}
    lin = None
    start = time.perf_counter()
    if config.method == "python":
        values, history, iterations, converged, lin, reason = _solve_python(
            graph, initial, config, keys, dims, initial_error
        )
        solver = "lm"
    else:
        values, history, iterations, converged = _solve_gtsam(graph, initial, config)
        solver = "gtsam-lm"
        reason = (
            "converged (GTSAM's criteria)"
            if converged
            else f"stopped by GTSAM's optimiser after {iterations} iterations"
        )
    wall_time = time.perf_counter() - start
    if not converged and suspects:
        reason += "; factor(s) " + ", ".join(str(m.index) for m in suspects[:10]) + (
            " have Jacobians that disagree with finite differences of their errors"
        )
    bad = _nonfinite_keys(values, keys)
    if bad:
        raise ValueError(f"LM result is not finite for key(s) {_fmt_keys(bad)}")
    if config.check_information and keys:
        _check_information(graph, values, keys, dims, lin)
    return SolveResult(
        values=values,
        history=history,
        iterations=iterations,
        wall_time=wall_time,
        converged=converged,
        solver=solver,
        covariance_fn=_LazyMarginals(graph, values) if config.marginals else None,
        reason=reason,
    )
