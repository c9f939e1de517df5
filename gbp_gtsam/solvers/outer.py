"""GBP as the linear solver of a damped Gauss–Newton (Levenberg–Marquardt) outer loop.

One outer iteration at the estimate ``x_k``:

1. every nonlinear factor is linearized at ``x_k`` (manifold charts at ``x_k``);
2. each variable gets a unary damping potential ``λ·D`` centred at ``x_k`` (``D`` the
   diagonal of its Hessian block, ``Σ_f diag Λ_f[s, s]``, clamped; Marquardt's scaling);
3. GBP solves the damped linear Gaussian system, its messages warm-started from the last
   solve; the charts do not move during it (``iterate(recentre=False)``), so the
   potentials are an exact linear model and a fixed point is its exact solution; at each
   residual check a subspace step (:class:`_Subspace`, flexible GCR with GBP as the
   preconditioner) moves the means to the model's minimum over GBP's recent moves;
4. the graph error at ``x_k ⊕ δ`` decides: a decrease is accepted (``λ`` shrinks, the
   charts move to ``x_{k+1}`` and the messages are shifted into them), an increase
   rejected (``λ`` grows, the same linear model is solved on from the current messages).

Every step is local (a factor's messages, a variable's belief and its damping, which it
computes from its own factors' potentials); the accept test is one global sum of the
factor errors per outer iteration, as :func:`~gbp_gtsam.solvers.solve_gbp` sums the
error after each iteration. A fixed point of the damped system with ``δ = 0`` is a
stationary point of the cost whatever ``λ`` is: ``(H + λD) δ = −g`` gives ``g = 0``.
The damping makes every belief full rank from the first iteration (a variable no factor
has informed yet still has its damping), which is what lets messages start on graphs
where plain GBP cannot (a factor on many variables passes nothing until all but one
are known).
"""

# long module: the outer loop, its linear solve and its restarts share one _Outer record

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import gtsam
import numpy as np
import scipy.sparse as sp

from gbp_gtsam.factors.kind import FactorKind, Params
from gbp_gtsam.solvers.endings import budget_note
from gbp_gtsam.solvers.engine import EngineOptions, GBPDivergenceError, GBPEngine
from gbp_gtsam.solvers.graph import FactorGroup, Variables, analyse, restore_fixed_points
from gbp_gtsam.solvers.identifiability import check_identifiable
from gbp_gtsam.solvers.jacobian_check import check_jacobians
from gbp_gtsam.solvers.multigrid import (
    PRECISION_SETTLED,
    Hierarchy,
    assemble,
    inject,
    means_vector,
)
from gbp_gtsam.solvers.result import IterationRecord, SolveResult
from gbp_gtsam.solvers.rotation_init import InitReport, initialised_values

Array = np.ndarray

#: label prefix of the damping groups (one per tangent dimension)
DAMPING_LABEL = "lm-damping"


@dataclass(frozen=True)
class GBPLMConfig:
    """Options of :func:`solve_gbp_lm`. Errors are GTSAM's ``Σ ½ |e|²_Σ``.

    Attributes:
        max_iterations: GBP iterations (message passes) to run at most, in all.
        max_linearizations: outer iterations (linearizations) at most.
        inner_iterations: GBP iterations per linear solve at most (then the step is
            tried as it is).
        inner_tolerance: a linear solve stops when no mean moved by more than this
            fraction of the step's largest component in an iteration ...
        tolerance: ... or by this (tangent units): also the step size below which the
            outer loop has converged.
        relative_tolerance: converged when an accepted step lowers the error by at most
            this fraction of it (and its largest component is below ``tolerance``).
        lambda_initial: initial damping λ (relative to the Hessian diagonal ``D``).
        lambda_factor: λ is divided by this after an accepted step, multiplied after a
            rejected one.
        lambda_min: λ is never lowered below this.
        lambda_max: give up (no decrease found) once λ would exceed this.
        min_diagonal: lower clamp of ``D`` (a direction no factor informs is damped by
            ``λ·min_diagonal``).
        damping: message damping α in [0, 1) of the inner GBP iterations.
        seed: seed of the engine's generator.
        check_information: refuse variables no factor can inform before iterating
            (:mod:`~gbp_gtsam.solvers.identifiability`).
        multigrid: ``"exact"`` (default): a coarse correction from rigid aggregates of
            variables, the coarse system solved exactly (two-grid); ``"jacobi"``: a
            V-cycle smoothed by block Jacobi, local down to a few variables; None: GBP
            alone (:mod:`~gbp_gtsam.solvers.multigrid`).
        multigrid_every: GBP iterations between coarse corrections (and residual checks).
        initialise: start Pose2/Pose3 graphs from the rotation-first estimate when it has
            the lower error (:mod:`~gbp_gtsam.solvers.rotation_init`).
        init_iterations: GBP iterations per linear system of the initialisation at most.
        init_tolerance: step size at which those systems count as solved.
        target_error: stop (``converged=False``, reason says so) once an accepted
            estimate's error is at most this (e.g. 1.01 times a known optimum).
        max_seconds: stop once the solve has run this long (wall time from the call,
            checked before every GBP iteration, the initialisation's included).
        check_jacobians: compare user-written factors' Jacobians with finite differences
            first (:mod:`~gbp_gtsam.solvers.jacobian_check`; warns).
        subspace: accelerate each linear solve by a subspace step at every residual
            check (:class:`_Subspace`: flexible GCR with GBP as the preconditioner),
            keeping this many earlier directions (1: a flexible conjugate-gradient step;
            0: no subspace step, GBP and the coarse correction alone). Measured on
            GTSAM's spherical-camera SFM: without it a linear solve lowers its residual
            by 10 % in 200 GBP iterations and the outer loop converges linearly (19 % of
            the error per linearization, 12,600 GBP iterations to ``f* + 1e-9 f0``).
        verbose: print one line per linear solve.
    """

    max_iterations: int = 5000
    max_linearizations: int = 100
    inner_iterations: int = 200
    inner_tolerance: float = 1e-1
    tolerance: float = 1e-9
    relative_tolerance: float = 1e-12
    lambda_initial: float = 1e-2
    lambda_factor: float = 10.0
    lambda_min: float = 1e-8
    lambda_max: float = 1e8
    min_diagonal: float = 1e-6
    damping: float = 0.0
    seed: int = 0
    multigrid: str | None = "exact"
    multigrid_every: int = 2
    initialise: bool = True
    init_iterations: int = 500
    init_tolerance: float = 1e-5
    target_error: float | None = None
    max_seconds: float | None = None
    check_information: bool = True
    check_jacobians: bool = True
    subspace: int = 4
    verbose: bool = False

    def __post_init__(self) -> None:
        for name in ("max_iterations", "max_linearizations", "inner_iterations"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}={v!r}; expected an integer >= 1")
        v = self.subspace
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ValueError(f"subspace={v!r}; expected an integer >= 0 (0: off)")
        for name in ("inner_tolerance", "tolerance", "relative_tolerance", "min_diagonal"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name}={v!r}; expected a finite number >= 0")
        if not self.lambda_factor > 1.0:
            raise ValueError(f"lambda_factor={self.lambda_factor}; expected > 1")
        if not 0.0 < self.lambda_min <= self.lambda_initial <= self.lambda_max:
            raise ValueError(
                "need 0 < lambda_min <= lambda_initial <= lambda_max, got "
                f"{self.lambda_min}, {self.lambda_initial}, {self.lambda_max}"
            )
        if not 0.0 <= self.damping < 1.0:
            raise ValueError(f"damping={self.damping}; expected 0 <= damping < 1")


@dataclass(frozen=True)
class _DampingKind(FactorKind):
    """The LM damping of the variables of one tangent dimension: a unary potential whose
    numbers the outer loop loads (``load_potentials``); not part of the cost."""

    d: int
    name = DAMPING_LABEL
    linear = True

    @property
    def dims(self) -> tuple[int, ...]:
        return (self.d,)

    @property
    def residual_dim(self) -> int:
        return self.d

    def errors(self, xs: object, params: Params) -> Array:
        """Zero: the damping is the solver's, not a term of the graph's error."""
        return np.zeros(np.shape(xs[0])[0])  # type: ignore[index]


@dataclass
class _Outer:
    """The outer loop's state: the engine, the damping groups, λ, the estimate."""

    engine: GBPEngine
    damping_groups: list[int]  # engine group index per class
    model_groups: list[int]  # every other group
    lam: float
    error: float
    anchor: list[Array] = field(default_factory=list)  # per class (d, V_c): x_k (vectors)
    diag: list[Array] = field(default_factory=list)  # per class (d, V_c): D
    hierarchy: Hierarchy | None = None
    A: sp.csr_matrix | None = None  # the current linear model (damping included) ...
    b: Array = field(default_factory=lambda: np.zeros(0))  # ... A δ = b
    scale: Array = field(default_factory=lambda: np.zeros(0))  # 1 / sqrt(diag A)
    gradient: float = math.inf  # scaled |b - A x_k| at the current linearization
    previous_gradient: float = math.inf  # ... at the one before
    forcing: float = math.inf  # the relative residual the linear solve must reach
    rounding: float = 0.0  # a residual this small is rounding (1e-12 of |b|, scaled)
    iterations: int = 0
    linearizations: int = 0
    restarts: int = 0  # linear solves that diverged
    lam_floor: float = 0.0  # λ is not lowered below this (one diverged GBP solve below it)
    message_damping: float = 0.0  # of the model groups' messages (raised when GBP diverges)
    t0: float = field(default_factory=time.perf_counter)
    history: list[IterationRecord] = field(default_factory=list)
    accepted: list[float] = field(default_factory=list)  # the error at x_0 and each accepted step
    unsettled: int = 0  # linear solves in a row that ran out of inner_iterations
    reached: float = math.nan  # the last linear solve's scaled residual / the gradient


def _build(variables: Variables, groups: list[FactorGroup], config: GBPLMConfig) -> GBPEngine:
    """An engine over ``groups`` plus one damping group per tangent dimension."""
    dims = np.asarray(variables.dims, dtype=np.int64)
    extra = []
    for d in np.unique(dims).tolist():
        ids = np.flatnonzero(dims == d)
        extra.append(
            FactorGroup(f"{DAMPING_LABEL}-{d}", (d,), ids[:, None], kind=_DampingKind(d), params={})
        )
    opts = EngineOptions(
        damping=config.damping,
        relinearize="threshold",
        relinearize_threshold=math.inf,  # relinearized by the outer loop only
        # the damping makes every belief positive definite: no rank test (a belief whose
        # information spans 1e-9 of its largest entry is still information here: an IMU
        # pose's 1e7 in position next to 1 in a bias direction)
        rank_tolerance=0.0,
    )
    return GBPEngine(variables, groups + extra, opts, rng=np.random.default_rng(config.seed))


def _hessian_diagonal(out: _Outer) -> list[Array]:
    """Per class, ``(d, V_c)``: the diagonal of each variable's Hessian block, the sum of
    its factors' potential diagonals (skipped factors contribute nothing)."""
    eng = out.engine
    diag = [np.zeros((cl.d, cl.var.size)) for cl in eng.classes]
    for gi in out.model_groups:
        gs = eng.groups[gi]
        if gs.g.size == 0:
            continue
        if gs.rank1:
            dd = gs.vec**2
        else:
            dd = np.einsum("iib->ib", gs.lam)
        dd = np.where(gs.active[None, :], dd, 0.0)
        for s, c in enumerate(gs.cls):
            loc = eng.loc[gs.g.var[:, s]]
            ix = gs.slot_idx[s]
            for j in range(ix.size):
                diag[c][j] += np.bincount(loc, weights=dd[ix[j]], minlength=diag[c].shape[1])
    return diag


def _load_damping(out: _Outer, config: GBPLMConfig) -> None:
    """Set every variable's damping potential ``λ·D`` centred at ``x_k``."""
    eng = out.engine
    for c, gi in enumerate(out.damping_groups):
        cl = eng.classes[c]
        w = out.lam * np.maximum(out.diag[c], config.min_diagonal)  # (d, V)
        lam = np.zeros((cl.d, cl.d, cl.var.size))
        idx = np.arange(cl.d)
        lam[idx, idx, :] = w
        eta = w * out.anchor[c]
        eng.load_potentials(gi, lam, eta)
    out.A, out.b = assemble(eng)
    diag = out.A.diagonal()
    out.scale = 1.0 / np.sqrt(np.where(diag > 0, diag, 1.0))
    out.gradient = float(np.linalg.norm(out.scale * (out.b - out.A @ _anchor_vector(out))))
    out.rounding = 1e-12 * float(np.linalg.norm(out.scale * out.b))
    if out.hierarchy is not None:
        out.hierarchy.update(eng, out.A, out.b)


def _anchor_vector(out: _Outer) -> Array:
    """``x_k`` in fine dof order."""
    return means_vector(out.engine, out.anchor)


def _anchor(eng: GBPEngine) -> list[Array]:
    """Per class, the current estimate in the engine's coordinates: vector means, zero
    tangents for manifold variables (their charts are at the estimate)."""
    out = []
    for cl in eng.classes:
        a = cl.mean.copy()
        a[:, cl.man] = 0.0
        out.append(a)
    return out


def _step_size(out: _Outer) -> float:
    """Largest component of the current step ``δ`` (means against ``x_k``)."""
    return max(
        (float(np.abs(cl.mean - a).max()) if cl.var.size else 0.0)
        for cl, a in zip(out.engine.classes, out.anchor, strict=True)
    )


def _linearize(out: _Outer, config: GBPLMConfig) -> None:
    """Linearize at the current estimate and load the damping there."""
    eng = out.engine
    eng.relinearize(out.model_groups)
    out.linearizations += 1
    out.anchor = _anchor(eng)
    out.diag = _hessian_diagonal(out)
    out.previous_gradient = out.gradient
    _load_damping(out, config)
    ratio = out.gradient / out.previous_gradient if math.isfinite(out.previous_gradient) else 1.0
    out.forcing = min(config.inner_tolerance, 0.9 * ratio**2)


def _inner_solve(out: _Outer, config: GBPLMConfig) -> tuple[float, bool]:
    """See :func:`_linear_solve`; a diverging solve raises :class:`_InnerDivergence`."""
    return _linear_solve(out, config)


class _InnerDivergence(Exception):
    """GBP on the current linear model diverged (its residual grew past ``DIVERGED``
    times the gradient, or a mean went non-finite)."""


#: a linear solve has diverged when its scaled residual exceeds this multiple of the
#: gradient it started from (GBP on a model that is not walk-summable: the damping is
#: raised and the messages restarted)
DIVERGED = 1e3
#: ... or when it has grown past this multiple of the smallest residual of the solve
#: (GBP diverging slowly: on the IMU graph at λ = 1e-4 the residual doubles every 100
#: iterations; waiting for DIVERGED costs a thousand iterations)
GROWN = 10.0
#: ... or when it grew over each of the last two spans of this many iterations (on a
#: 12-pose prefix of example.graph at λ = 1e-2 GBP diverges by 0.3 % per iteration)
SPAN = 20
#: message damping after the first diverged linear solve, and the most it is raised to
#: (then λ is raised instead); measured on that prefix: 0.5 turns a growth of 0.3 % per
#: iteration into a decrease of 1.5 %
FIRST_DAMPING = 0.5
MAX_DAMPING = 0.75


class _Subspace:
    """Subspace acceleration of a linear solve (flexible GCR, GBP and the coarse
    correction its preconditioner): at each residual check the means move from the
    last check's ``x`` to the point of ``x + span{Δ, p_1 .. p_depth}`` that minimises
    the quadratic model ``½ yᵀAy − bᵀy``, ``Δ`` what GBP did since the last check and
    ``p_i`` the moves of the ``depth`` checks before; the move is injected into the
    messages as the coarse correction is. The minimum is never above the model at
    ``x`` (the span holds ``0``), so the step cannot undo GBP's progress. Its global
    part is a ``(depth + 1)²`` system of inner products (scalar sums of local terms,
    like the residual norm); the products with ``A`` are local (one per check: ``AΔ``
    is the change of the residual)."""

    def __init__(self, depth: int = 1) -> None:
        self.depth = depth  # previous directions kept
        self.x: Array | None = None  # the means at the last check (fine dofs)
        self.r: Array | None = None  # their residual b − A x
        self.P: list[Array] = []  # the previous directions and ...
        self.AP: list[Array] = []  # ... A times them

    def step(self, out: _Outer, r: Array, pending: Array | None = None) -> Array:
        """Accelerate from the means plus ``pending`` (a coarse correction not yet
        injected: both go into the messages in one injection), whose residual is ``r``;
        the residual after."""
        eng = out.engine
        assert out.A is not None
        x = means_vector(eng) if pending is None else means_vector(eng) + pending
        move = self._move(x, r)
        if move is None and pending is None:
            return r
        total = np.zeros_like(x)
        for part in (pending, move):
            if part is not None:
                total += part
        inject(eng, total, out.model_groups)
        x_new = means_vector(eng)
        r_new = np.asarray(out.b - out.A @ x_new)
        if move is not None and self.x is not None and self.r is not None:
            self.P = [x_new - self.x, *self.P][: self.depth]
            self.AP = [self.r - r_new, *self.AP][: self.depth]
        self.x, self.r = x_new, r_new
        return r_new

    def _move(self, x: Array, r: Array) -> Array | None:
        """The move from ``x`` (residual ``r``) to the subspace minimum, or None (the
        first check, or a degenerate system: the directions are then forgotten)."""
        if self.x is None or self.r is None:
            self.x, self.r = x, r
            return None
        d, Ad = x - self.x, self.r - r  # (A d = r_prev − r: no product needed)
        D, AD = np.stack([d, *self.P]), np.stack([Ad, *self.AP])
        # (einsum, not BLAS: OpenBLAS threads its dot products of long vectors, and on
        # a loaded machine their synchronisation cost ms each, measured on w10000)
        G = np.einsum("in,jn->ij", D, AD)
        rhs = np.einsum("in,n->i", D, self.r)
        coef = np.linalg.lstsq(G, rhs, rcond=1e-12)[0] if np.isfinite(G).all() else None
        if coef is None or not np.isfinite(coef).all() or G[0, 0] <= 0.0:
            self.x, self.r, self.P, self.AP = x, r, [], []
            return None
        return np.asarray(np.einsum("i,in->n", coef, D) - d)


def _check_divergence(out: _Outer, res: float, smallest: float) -> None:
    """Raise :class:`_InnerDivergence` when the scaled residual ``res`` of GBP's means
    is not finite, past ``DIVERGED`` times the gradient, or past ``GROWN`` times the
    ``smallest`` residual of the solve so far (and above rounding)."""
    if not math.isfinite(res) or res > DIVERGED * max(out.gradient, 1e-300):
        raise _InnerDivergence(f"residual {res:.3g} from a gradient of {out.gradient:.3g}")
    if res > GROWN * smallest and res > out.rounding:
        raise _InnerDivergence(f"residual grew from {smallest:.3g} to {res:.3g}")


def _linear_solve(out: _Outer, config: GBPLMConfig) -> tuple[float, bool]:
    """GBP on the current linear model until it is solved well enough or
    ``inner_iterations``; returns ``(largest step component, settled)``.

    Settled (inexact Newton): the precisions have stopped changing and the residual
    ``|b − A μ|`` (scaled by ``diag(A)^{-1/2}``) is below ``forcing`` times its value at
    ``x_k`` (Eisenstat and Walker's second choice, ``0.9 (|g_k| / |g_{k−1}|)²`` at most
    ``inner_tolerance``: tight when the outer loop converges fast, loose when it cannot,
    e.g. on a large-residual problem), or it is rounding (1e-12 of ``|b|``). The
    multigrid correction, when there is one, is added every ``multigrid_every``
    iterations, from the same residual, then the subspace step (``config.subspace``). A
    residual of GBP's means past ``DIVERGED`` times the gradient or ``GROWN`` times the
    smallest so far, or a non-finite belief, raises :class:`_InnerDivergence`.
    """
    eng = out.engine
    assert out.A is not None
    forcing = out.forcing
    out.reached = math.nan
    subspace = _Subspace(config.subspace)
    smallest_raw = math.inf  # GBP's smallest residual in this solve
    trail: dict[int, float] = {}  # GBP iteration of this solve -> residual then
    for k in range(1, config.inner_iterations + 1):
        if _spent(out, config):  # (a budget binds inside a linear solve too)
            break
        with np.errstate(over="ignore", invalid="ignore"):  # (checked below: divergence)
            change = eng.iterate(recentre=False)
        assert change is not None
        out.iterations += 1
        if not (math.isfinite(change) and all(np.isfinite(cl.bel).all() for cl in eng.classes)):
            raise _InnerDivergence(f"a belief went non-finite (mean change {change:.3g})")
        if k % config.multigrid_every:
            continue
        if eng.lam_change > PRECISION_SETTLED:
            continue  # the precisions are still being passed on
        r = out.b - out.A @ means_vector(eng)
        pending = None  # (with the subspace step: injected with its move, in one pass)
        if out.hierarchy is not None:
            pending = out.hierarchy.correction(r)
            if config.subspace == 0:
                inject(eng, pending, out.model_groups)
                r, pending = out.b - out.A @ means_vector(eng), None
            else:
                r = r - out.A @ pending
        # the divergence tests judge GBP's own residual, against GBP's own smallest
        # (before the subspace step: its energy minimisation lets the residual norm rise
        # and fall, and GBP's next iterations from a state it reached start above it)
        raw = float(np.linalg.norm(out.scale * r))
        _check_divergence(out, raw, smallest_raw)
        smallest_raw = min(smallest_raw, raw)
        if config.subspace > 0:
            r = subspace.step(out, r, pending)
        res = float(np.linalg.norm(out.scale * r))
        out.reached = res / max(out.gradient, 1e-300)
        trail[k] = res
        before, long_before = trail.get(k - SPAN), trail.get(k - 2 * SPAN)
        if (
            config.subspace == 0  # (steady growth: of GBP's residual, not of an accelerated one)
            and long_before is not None
            and before is not None
            and res > before > long_before
        ):
            raise _InnerDivergence(
                f"residual grew steadily over {2 * SPAN} iterations, {long_before:.3g} -> {res:.3g}"
            )
        if res <= max(forcing * out.gradient, out.rounding):
            out.unsettled = 0
            return _step_size(out), True
    else:
        out.unsettled += 1  # (ran out of inner_iterations, not of max_iterations)
    return _step_size(out), False


def solve_gbp_lm(
    graph: gtsam.NonlinearFactorGraph,
    initial: gtsam.Values,
    config: GBPLMConfig | None = None,
) -> SolveResult:
    """Minimise ``graph.error`` from ``initial`` by Levenberg–Marquardt with GBP as its
    linear solver (see the module docstring).

    Returns:
        A :class:`SolveResult` (``solver="gbp-lm"``): the estimate, one
        :class:`IterationRecord` per linear solve (``iteration``: GBP iterations so far,
        ``error`` at the step's candidate), ``iterations`` (GBP iterations in all),
        ``converged`` True when a linear solve settled on a step below ``tolerance`` (a
        stationary point), and ``reason``.

    Raises:
        ValueError: bad input, as :func:`~gbp_gtsam.solvers.solve_gbp`.
    """
    config = config or GBPLMConfig()
    t0 = time.perf_counter()
    if graph.size() == 0 or graph.nrFactors() == 0:
        raise ValueError("the graph has no factors: nothing to solve")
    variables, groups = analyse(graph, initial)
    if config.check_information:
        check_identifiable(graph, initial, variables, groups)
    if config.check_jacobians:
        check_jacobians(graph, initial, config.seed)
    report, used = InitReport(), False
    if config.initialise:
        start, report, used = initialised_values(
            graph.error,
            initial,
            variables,
            groups,
            lambda v, g, f: solve_linear(v, g, config, f, t0=t0),
        )
        if used:
            fixed = variables.fixed
            variables = Variables.from_values(start, [int(k) for k in variables.keys])
            variables.fixed = fixed
        if config.verbose:
            print(f"[gbp-lm] initialisation: {report} used {used}")
    out, converged, reason = run(variables, groups, config, t0=t0)
    if config.initialise and not report.settled and reason.startswith("max_seconds"):
        reason += (
            f"; the rotation-first initialisation did not settle in it ({report.seconds:.3g} s, "
            f"{report.rotation_iterations} + {report.translation_iterations} GBP iterations, "
            f"{'used' if used else 'not used'}: initialise=False skips it)"
        )
    result = _result(out, converged, reason, t0)
    result.values = restore_fixed_points(result.values, initial, variables.fixed)
    return result


def run(
    variables: Variables,
    groups: list[FactorGroup],
    config: GBPLMConfig,
    frames: Array | None = None,
    t0: float | None = None,
) -> tuple[_Outer, bool, str]:
    """The outer loop on ``groups`` from the values in ``variables``: its final state,
    whether it converged, and how it ended (``frames``: see
    :attr:`~gbp_gtsam.solvers.multigrid.Hierarchy.frames`)."""
    engine = _build(variables, groups, config)
    n = len(groups)
    out = _Outer(
        engine,
        damping_groups=list(range(n, len(engine.groups))),
        model_groups=list(range(n)),
        lam=config.lambda_initial,
        error=engine.total_error(),
        message_damping=config.damping,
    )
    out.accepted.append(out.error)
    if t0 is not None:
        out.t0 = t0
    if config.multigrid is not None:
        out.hierarchy = Hierarchy.build(engine, out.model_groups, config.multigrid, config.seed)
        if out.hierarchy is not None:
            out.hierarchy.frames = frames
    for gi in out.damping_groups:  # zero damping until the first linearization
        gs = engine.groups[gi]
        engine.load_potentials(gi, np.zeros((gs.D, gs.D, gs.g.size)), np.zeros((gs.D, gs.g.size)))
    converged, reason = _outer_loop(out, config)
    if not converged or engine.total_error() > out.error:
        _back_to_estimate(out)
    return out, converged, reason


def solve_linear(
    variables: Variables,
    groups: list[FactorGroup],
    config: GBPLMConfig,
    frames: Array | None = None,
    t0: float | None = None,
) -> tuple[Array, int, bool]:
    """The outer loop on a graph of linear factors on vector variables (one class), to
    ``init_tolerance``: its means ``(V, d)``, GBP iterations and whether it converged
    (the rotation-first initialisation's linear systems; ``t0``: when the solve that
    needs them started, for ``max_seconds``, which binds them too)."""
    lin = dataclasses.replace(
        config,
        initialise=False,
        verbose=False,
        tolerance=config.init_tolerance,
        max_iterations=config.init_iterations,
    )
    out, converged, _ = run(variables, groups, lin, frames, t0=t0)
    cl = out.engine.classes[0]
    means = np.empty((len(variables.dims), cl.d))
    means[cl.var] = cl.mean.T
    return means, out.iterations, converged


def _outer_loop(out: _Outer, config: GBPLMConfig) -> tuple[bool, str]:
    """Linearize, solve, accept or reject until converged or a budget runs out."""
    eng = out.engine
    _linearize(out, config)
    _prime(out)
    while True:
        spent = _spent(out, config)
        if spent:
            return False, spent + _budget_note(out, config)
        start, lam, forcing = out.iterations, out.lam, out.forcing
        try:
            step, settled = _inner_solve(out, config)
        except (GBPDivergenceError, _InnerDivergence) as exc:
            out.restarts += 1
            if config.verbose:
                print(f"[gbp-lm] lin {out.linearizations:3d} λ {lam:.1e}: diverged ({exc})")
            if out.message_damping < MAX_DAMPING:
                # a local remedy first: damped messages (GBP's fixed point is unchanged)
                out.message_damping = max(FIRST_DAMPING, 0.5 * (1.0 + out.message_damping))
                out.message_damping = min(out.message_damping, MAX_DAMPING)
                for gi in out.model_groups:
                    eng.groups[gi].damping = out.message_damping
                _restart_messages(out)
                continue
            out.lam *= config.lambda_factor
            out.lam_floor = max(out.lam_floor, out.lam)
            if out.lam > config.lambda_max:
                return False, (
                    f"diverged: GBP on the linearised system diverged even with damping "
                    f"λ = {config.lambda_max:g} ({exc})"
                )
            _load_damping(out, config)
            _restart_messages(out)
            continue
        new_error = eng.total_error()
        out.history.append(
            IterationRecord(out.iterations, new_error, step, time.perf_counter() - out.t0)
        )
        if config.verbose:
            print(
                f"[gbp-lm] lin {out.linearizations:3d} λ {lam:.1e} forcing {forcing:.1e} "
                f"GBP its {out.iterations - start:4d} (total {out.iterations:5d}) residual "
                f"{out.reached:.2e} of the gradient (asked {forcing:.1e}) settled {settled} "
                f"step {step:.3e} error {out.error:.6e} -> {new_error:.6e} "
                f"{'accepted' if new_error < out.error else 'rejected'}"
            )
        if settled and step <= config.tolerance and eng.lam_change <= 1e-6:
            return True, (
                f"converged after {out.iterations} GBP iterations, "
                f"{out.linearizations} linearizations"
            )
        if math.isfinite(new_error) and new_error < out.error:
            decrease = out.error - new_error
            out.error = new_error
            out.accepted.append(new_error)
            eng.recentre()
            out.lam = max(out.lam / config.lambda_factor, config.lambda_min, out.lam_floor)
            if (
                decrease <= config.relative_tolerance * new_error
                and settled
                and step < 1e3 * config.tolerance
            ):
                return True, "converged (negligible decrease)"
            if config.target_error is not None and new_error <= config.target_error:
                return False, (
                    f"reached the target error {config.target_error:.6g} after "
                    f"{out.iterations} GBP iterations"
                )
            if out.linearizations >= config.max_linearizations:
                return False, (
                    f"max_linearizations ({config.max_linearizations}) reached"
                    + _budget_note(out, config)
                )
            _linearize(out, config)
        else:
            out.lam *= config.lambda_factor
            if out.lam > config.lambda_max:
                return False, f"no step decreased the error, even at λ = {config.lambda_max:g}"
            _load_damping(out, config)


def _budget_note(out: _Outer, config: GBPLMConfig) -> str:
    """:func:`~gbp_gtsam.solvers.endings.budget_note` of the outer loop's record."""
    return budget_note(
        out.accepted,
        out.lam_floor,
        out.restarts,
        out.message_damping,
        out.unsettled,
        config.inner_iterations,
    )


def _spent(out: _Outer, config: GBPLMConfig) -> str:
    """Which budget of GBP iterations or seconds has run out ("" for none)."""
    if out.iterations >= config.max_iterations:
        return f"max_iterations ({config.max_iterations}) GBP iterations reached"
    if config.max_seconds is not None and time.perf_counter() - out.t0 > config.max_seconds:
        return f"max_seconds ({config.max_seconds:g} s) reached"
    return ""


def _restart_messages(out: _Outer) -> None:
    """Zero every message (a diverged linear solve leaves nothing worth keeping), then
    :func:`_prime` the beliefs."""
    for cl in out.engine.classes:
        cl.msg[:] = 0.0
        cl.inc[:] = 0.0
    out.engine.refresh_beliefs(means=False)
    _prime(out)


def _prime(out: _Outer) -> None:
    """One pass of the unary factors alone (priors and the damping): every belief is
    then positive definite before a factor on several variables first receives (from
    beliefs of zero information a joint Schur complement is all rounding: measured on
    the IMU graph, messages of 1e232 in one iteration)."""
    eng = out.engine
    masks = {
        gi: np.full(gs.g.size, len(gs.g.dims) == 1, dtype=bool) for gi, gs in enumerate(eng.groups)
    }
    eng.iterate(update=masks, recentre=False)


def _back_to_estimate(out: _Outer) -> None:
    """Set the means to the last accepted estimate ``x_k`` (a rejected or unfinished
    step is not returned)."""
    for cl, a in zip(out.engine.classes, out.anchor, strict=True):
        cl.pending[:] = False
        cl.mean = a.copy()
    out.engine._values_cache = None


def _result(out: _Outer, converged: bool, reason: str, t0: float) -> SolveResult:
    eng = out.engine
    return SolveResult(
        values=eng.values(),
        history=out.history,
        iterations=out.iterations,
        wall_time=time.perf_counter() - t0,
        converged=converged,
        solver="gbp-lm",
        covariances={},
        reason=reason,
    )
