"""Checks for users' own factors and graphs (and for this package's tests).

* :func:`assert_jacobians_match`: a kind's hand-written Jacobians equal central
  finite differences of its error (vector and Lie-group slots).
* :func:`assert_kernel_matches_custom_factor`: the kind's batched GBP kernel and
  its ``gtsam.CustomFactor`` give the same linearisation.
* :func:`assert_fast_path_matches`: a kind's fast ``linearize_batch_last`` gives the
  potentials of its generic :meth:`~gbp_gtsam.factors.FactorKind.linearize`.
* :func:`assert_kernel_shapes`: the kind's error, Jacobians and potentials have the
  documented batched shapes and are finite.
* :func:`gtsam_information_form`: ``(AᵀA, Aᵀ(A x0 + b))`` of any GTSAM factor, to compare
  a kind with a GTSAM factor of its own (e.g. ``PriorFactorVector``).
* :func:`assert_gbp_matches_lm`: GBP's fixed point equals the centralised LM
  optimum (and, on trees, its marginal covariances).
* :func:`assert_planner_reaches_joint_optimum`: at a planner state, the distributed
  planner's GBP (damped) reaches the joint LM optimum of that state's graph.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import gtsam
import numpy as np

from gbp_gtsam import lie
from gbp_gtsam.factors.kind import FactorKind, numeric_jacobians
from gbp_gtsam.solvers.gbp import GBPConfig, solve_gbp
from gbp_gtsam.solvers.graph import key_name
from gbp_gtsam.solvers.result import SolveResult

if TYPE_CHECKING:  # (the application, imported by the planner helper when it runs)
    from gbp_gtsam.scenarios.simulation.simulator import Simulator
    from gbp_gtsam.scenarios.studies.frozen import FrozenRun

Array = np.ndarray


def numerical_jacobians(
    kind: FactorKind,
    xs: Sequence[Array],
    params: Mapping[str, Array],
    eps: float | None = None,
    method: str = "central",
) -> tuple[Array, ...]:
    """Jacobians ``((B, m, d_i), ...)`` of ``kind``'s residual by differences over the
    whole batch (:func:`gbp_gtsam.factors.kind.numeric_jacobians`): central differences
    with step ``eps · max(1, |x|)`` on vector slots and ``eps`` along ``x · Exp(eps e_j)``
    on Lie-group slots (default ``eps`` ≈ 6e-6), or ``method="complex"`` steps."""
    _, jacs = numeric_jacobians(kind, xs, params, method=method, rel_step=eps)
    return jacs


def assert_jacobians_match(
    kind: FactorKind,
    xs: Sequence[Array],
    params: Mapping[str, Array],
    *,
    eps: float = 1e-6,
    rtol: float = 1e-5,
    atol: float = 1e-6,
) -> None:
    """Assert the hand-written Jacobians of ``kind`` equal central differences of its
    residual (the Jacobians the kit uses for a kind that leaves them out).

    Args:
        xs: ``(B, d_i)`` per variable (Lie-group slots: ``(B, *shape)``): the points to
            check (keep them away from non-smooth points of the factor).
        params: per-instance parameters ``(B, ...)``.
        eps: relative step (see :func:`numerical_jacobians`).

    Raises:
        AssertionError: naming the slot, instance and entry of the largest disagreement.
        ValueError: the kind has no hand-written Jacobians (nothing to compare).
    """
    if kind.numeric:
        raise ValueError(
            f"{kind.name}: its Jacobians are already numerical (it implements residual() "
            "only); nothing to check"
        )
    _, analytic = kind.checked_error(xs, params)
    numeric = numerical_jacobians(kind, xs, params, eps)
    for i, (a, n) in enumerate(zip(analytic, numeric, strict=True)):
        if not np.allclose(a, n, rtol=rtol, atol=atol):
            worst = np.unravel_index(np.argmax(np.abs(a - n)), a.shape)
            raise AssertionError(
                f"{kind.name}: Jacobian {i} differs from central differences; worst at "
                f"instance {worst[0]}, entry {worst[1:]}: analytic {a[worst]:.6g} vs "
                f"numerical {n[worst]:.6g}"
            )


def assert_fast_path_matches(
    kind: FactorKind,
    xs: Sequence[Array],
    params: Mapping[str, Array],
    *,
    exact: bool = True,
    rtol: float = 1e-12,
) -> None:
    """Assert the kind's :meth:`~gbp_gtsam.factors.FactorKind.linearize_batch_last`
    (an override: the engine's fast path) returns the potentials of the generic route
    (:meth:`FactorKind.linearize` at the same points, transposed), bit for bit with
    ``exact`` (else to ``rtol``). Pass only instances the kind does not skip (the
    engine linearizes only those)."""
    if not kind.has_linearize_batch_last:
        raise ValueError(f"{kind.name}: no fast path (linearize_batch_last not overridden)")
    xs = tuple(np.asarray(x, dtype=float) for x in xs)
    x0 = np.ascontiguousarray(kind.chart_point(xs).T)
    fast = kind.linearize_batch_last(xs, dict(params), x0)
    generic = FactorKind.linearize_batch_last(kind, xs, dict(params), x0)
    for name, f, g in zip(("eta", "lam", "error"), fast, generic, strict=True):
        f, g = np.asarray(f), np.asarray(g)
        if f.shape != g.shape:
            raise AssertionError(f"{kind.name}: fast {name} has shape {f.shape}, not {g.shape}")
        if exact and name != "error":
            same = np.array_equal(f, g)
        else:
            scale = max(1.0, float(np.abs(g).max(initial=0)))
            same = np.allclose(f, g, rtol=rtol, atol=rtol * scale)
        if not same:
            worst = np.unravel_index(np.argmax(np.abs(f - g)), f.shape)
            raise AssertionError(
                f"{kind.name}: fast path's {name} differs from linearize(); worst at "
                f"{worst}: fast {f[worst]!r} vs generic {g[worst]!r}"
            )


def gtsam_information_form(
    factor: gtsam.NonlinearFactor, values: gtsam.Values, x0: Array
) -> tuple[Array, Array]:
    """Information form ``(AᵀA, Aᵀ(A x0 + b))`` ``((D, D), (D,))`` of ``factor.linearize``.

    Args:
        factor: any GTSAM factor on ``D`` stacked tangent coordinates.
        values: the linearisation point (must hold the factor's keys).
        x0: ``(D,)`` the point's chart coordinates, in the factor's key order (vector
            variables: the vectors; Lie-group variables: 0, the tangent at the point), so
            that the information vector is in the same absolute coordinates as
            :attr:`~gbp_gtsam.factors.kind.Linearization.eta`.
    """
    A, rhs = factor.linearize(values).jacobian()
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (A.shape[1],):
        raise ValueError(
            f"x0 has shape {x0.shape}; the factor on keys "
            f"{[key_name(k) for k in factor.keys()]} has {A.shape[1]} tangent coordinates"
        )
    return A.T @ A, A.T @ (A @ x0 + rhs)


def _instance_values(
    kind: FactorKind, keys: Sequence[int], xs: Sequence[Array], b: int
) -> gtsam.Values:
    """GTSAM ``Values`` holding instance ``b`` of ``xs`` on ``keys``."""
    values = gtsam.Values()
    for k, x, space in zip(keys, xs, kind.spaces, strict=True):
        if space == lie.VECTOR:
            values.insert(k, np.asarray(x[b], dtype=float))
        else:
            values.insert(k, lie.GROUPS[space].to_gtsam(np.asarray(x[b], dtype=float)))
    return values


def assert_kernel_matches_custom_factor(
    kind: FactorKind,
    xs: Sequence[Array],
    params: Mapping[str, Array],
    *,
    rtol: float = 1e-9,
    atol: float = 1e-9,
    instances: Sequence[int] | None = None,
    skipped_are_zero: bool = False,
) -> None:
    """Assert ``kind.linearize`` equals each instance's ``CustomFactor.linearize()``.

    Compared in information form (:func:`gtsam_information_form`): ``AᵀA`` vs ``lam`` and
    ``Aᵀ(A x0 + b)`` vs ``eta`` (``atol`` scaled by ``max(1, largest entry)``), and the
    factor-graph error.

    Args:
        xs: ``(B, d_i)`` per variable (Lie-group slots: ``(B, *shape)``).
        params: per-instance parameters ``(B, ...)``.
        instances: the batch indices to compare (default: all ``B``).
        skipped_are_zero: also compare instances the kind skips (``active`` False), where
            the kernel's potential is zero: for a kind whose Jacobian vanishes wherever it
            skips, GTSAM's linearisation must be zero there too. By default skipped
            instances are compared on their error only (skipping is a GBP-side choice).

    Raises:
        AssertionError: naming the kind, the instance and the quantity that differs.
    """
    lin = kind.linearize(xs, params)
    keys = list(range(1, len(xs) + 1))
    for b in instances if instances is not None else range(xs[0].shape[0]):
        factor = kind.custom_factor(keys, **{k: np.asarray(v)[b] for k, v in params.items()})
        values = _instance_values(kind, keys, xs, b)
        x0 = kind.chart_point([np.asarray(x[b : b + 1], dtype=float) for x in xs])[0]
        lam, eta = gtsam_information_form(factor, values, x0)
        if lin.active[b] or skipped_are_zero:
            np.testing.assert_allclose(
                lin.lam[b],
                lam,
                rtol=rtol,
                atol=atol * max(1, abs(lam).max()),
                err_msg=f"{kind.name} instance {b}: information",
            )
            np.testing.assert_allclose(
                lin.eta[b],
                eta,
                rtol=rtol,
                atol=atol * max(1, abs(eta).max()),
                err_msg=f"{kind.name} instance {b}: information vector",
            )
        np.testing.assert_allclose(
            lin.error[b],
            factor.error(values),
            rtol=rtol,
            atol=atol,
            err_msg=f"{kind.name} instance {b}: error",
        )


def assert_kernel_shapes(
    kind: FactorKind, xs: Sequence[Array], params: Mapping[str, Array]
) -> None:
    """Assert the batched shapes of ``kind``'s outputs for ``B = len(xs[0])`` instances.

    Error ``(B, m)``, Jacobians ``(B, m, d_i)`` (checked by
    :meth:`~gbp_gtsam.factors.kind.FactorKind.checked_error`), and the potentials of
    :meth:`~gbp_gtsam.factors.kind.FactorKind.linearize`: ``eta`` ``(B, D)``, ``lam``
    ``(B, D, D)``, ``active`` and ``error`` ``(B,)``, ``row`` ``(B, D)`` when ``m = 1``
    (else None), with ``lam``, ``eta`` and ``error`` finite.

    Raises:
        AssertionError: naming the kind, the output and its shape.
        FactorShapeError: from ``checked_error`` (wrong-shaped or non-finite error).
    """
    batch = xs[0].shape[0]
    m = kind.residual_dim
    kind.checked_error(xs, params)
    lin = kind.linearize(xs, params)
    D = int(sum(kind.dims))
    expected: dict[str, tuple[int, ...] | None] = {
        "eta": (batch, D),
        "lam": (batch, D, D),
        "active": (batch,),
        "error": (batch,),
        "row": (batch, D) if m == 1 else None,
    }
    for name, shape in expected.items():
        got = getattr(lin, name)
        got_shape = None if got is None else np.shape(got)
        if got_shape != shape:
            raise AssertionError(
                f"{kind.name}: linearize().{name} has shape {got_shape}, expected {shape}"
            )
    for name in ("lam", "eta", "error"):
        if not np.all(np.isfinite(getattr(lin, name))):
            raise AssertionError(f"{kind.name}: linearize().{name} is not finite")


def assert_gbp_matches_lm(
    graph: gtsam.NonlinearFactorGraph,
    initial: gtsam.Values,
    gbp: GBPConfig | None = None,
    *,
    atol: float = 1e-6,
    covariance_rtol: float | None = None,
    reference: SolveResult | None = None,
) -> tuple[SolveResult, SolveResult]:
    """Assert GBP's means equal the centralised LM optimum from the same start.

    Args:
        gbp: GBP options (default: :class:`GBPConfig` with 1,000 iterations).
        atol: largest allowed tangent-space difference of any mean component.
        covariance_rtol: if given, also assert GBP's marginal covariances equal
            GTSAM's ``Marginals`` at the optimum to this relative tolerance (exact
            on trees; on loopy graphs GBP is overconfident).
        reference: a precomputed reference solve (default: :func:`solve_lm`).

    Returns:
        ``(gbp_result, reference)``.
    """
    from gbp_gtsam.solvers.lm import solve_lm

    ref = reference if reference is not None else solve_lm(graph, initial)
    res = solve_gbp(graph, initial, gbp or GBPConfig(max_iterations=1000))
    delta = ref.values.localCoordinates(res.values)
    keys = ref.values.keys()
    worst, worst_key = 0.0, None
    for k in keys:
        gap = float(np.abs(delta.at(k)).max())
        if not gap <= worst:  # a non-finite gap is the worst
            worst, worst_key = gap, k
            if not math.isfinite(gap):
                break
    if not worst <= atol:
        where = "no variable" if worst_key is None else key_name(worst_key)
        raise AssertionError(
            f"GBP mean of {where} differs from LM by {worst:.3g} > {atol:g} "
            f"after {res.iterations} iterations (converged={res.converged})"
        )
    if covariance_rtol is not None:
        marginals = gtsam.Marginals(graph, ref.values)
        for k in keys:
            ours, theirs = res.marginal_covariance(k), marginals.marginalCovariance(k)
            scale = np.abs(theirs).max()
            if not np.allclose(ours, theirs, rtol=covariance_rtol, atol=covariance_rtol * scale):
                raise AssertionError(
                    f"GBP marginal covariance of {key_name(k)} differs from GTSAM's: "
                    f"largest gap {np.abs(ours - theirs).max():.3g} (scale {scale:.3g})"
                )
    return res, ref


def assert_planner_reaches_joint_optimum(
    sim: Simulator,
    iterations: int = 200,
    tol: float = 1e-8,
    **settings: object,
) -> FrozenRun:
    """Assert that GBP at ``sim``'s current state reaches the joint optimum.

    ``sim`` is a :class:`~gbp_gtsam.scenarios.simulation.simulator.Simulator` (not changed); GBP
    runs
    ``iterations`` internal + external passes from zero messages with ``settings``
    (planner fields; default: every message damped, ``damping = 0.5``), and its horizon
    positions must be
    within ``tol`` m of the joint LM optimum of the same graph
    (:func:`~gbp_gtsam.scenarios.studies.frozen.run_frozen`). Returns the
    :class:`~gbp_gtsam.scenarios.studies.frozen.FrozenRun`.

    Raises:
        AssertionError: naming the gap after the last iteration and its trend.
    """
    from gbp_gtsam.scenarios.studies.frozen import run_frozen

    settings = settings or {"damping": 0.5}
    run = run_frozen(sim, iterations, **settings)
    if not run.final_gap <= tol:
        tail = ", ".join(f"{g:.2e}" for g in run.position_gap[-5:])
        raise AssertionError(
            f"GBP at this planner state is {run.final_gap:.3e} m from the joint optimum after "
            f"{iterations} iterations (expected <= {tol:g}); last gaps: {tail}; settings "
            f"{settings}"
        )
    return run
