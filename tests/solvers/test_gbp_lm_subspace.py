"""solve_gbp_lm's subspace step (flexible GCR with GBP as the preconditioner) on GTSAM's
spherical-camera SFM, where without it the outer loop converged linearly, and on a
linear grid, against GTSAM's solution."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from slam_graphs import max_gap, spherical_sfm

from gbp_gtsam.solvers import LMConfig, solve_lm
from gbp_gtsam.solvers.outer import GBPLMConfig, solve_gbp_lm
from gbp_gtsam.solvers.result import SolveResult


def _accepted(f0: float, r: SolveResult) -> list[float]:
    """The error at the start and after each accepted step (a candidate below the
    current error is accepted: the outer loop's rule)."""
    out = [f0]
    for h in r.history:
        if h.error < out[-1]:
            out.append(h.error)
    return out


def _ratios(errors: list[float], floor: float) -> list[float]:
    """Error ratios of consecutive accepted steps that start above ``floor``."""
    return [b / a for a, b in zip(errors, errors[1:], strict=False) if a > floor]


def test_spherical_sfm_reaches_lm_optimum_superlinearly() -> None:
    """Measured before the subspace step (commit 5ceb78f): every 200-iteration linear
    solve lowered its residual only to 0.90 of its start, the error fell 19 % per
    linearisation, and 12,614 GBP iterations reached f* + 1e-9 f0 (19,814 in 100
    linearisations, not converged). Now: LM's optimum, converged, and the error falls by
    at least 20x per linearisation after the first (measured 0.001-0.009 and below)."""
    g, v = spherical_sfm()
    f0 = g.error(v)
    lm = solve_lm(g, v, LMConfig(marginals=False))
    assert lm.converged and g.error(lm.values) < 1e-20 * f0  # (noise-free: f* ≈ 0)
    r = solve_gbp_lm(g, v)
    assert r.converged, r.reason
    assert max_gap(r.values, lm.values) < 1e-6
    assert r.iterations <= 2000  # (measured 970)
    ratios = _ratios(_accepted(f0, r), floor=1e-12 * f0)
    assert len(ratios) >= 5, ratios
    assert max(ratios[1:]) < 0.05, ratios


def test_spherical_sfm_without_the_subspace_step_converges_linearly() -> None:
    """The measurement the subspace step answers: with ``subspace=0`` (GBP and the coarse
    correction alone) the error falls by a near-constant 19 % per linearisation."""
    g, v = spherical_sfm()
    f0 = g.error(v)
    r = solve_gbp_lm(g, v, GBPLMConfig(subspace=0, max_iterations=1200))
    assert not r.converged and r.reason.startswith("max_iterations (1200)"), r.reason
    last = _ratios(_accepted(f0, r), floor=0.0)[-3:]
    assert all(0.7 < q < 0.9 for q in last), last  # (measured 0.81)


def _linear_grid(n: int = 8) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """An n x n grid of 2-d vectors, a BetweenFactorVector along every edge (seeded
    offsets), one prior; initial values zero: a linear, loopy, poorly conditioned
    system (its diameter is 2n)."""
    rng = np.random.default_rng(3)
    noise = gtsam.noiseModel.Isotropic.Sigma(2, 0.1)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(gtsam.PriorFactorVector(0, np.zeros(2), gtsam.noiseModel.Isotropic.Sigma(2, 0.01)))
    for i in range(n):
        for j in range(n):
            k = i * n + j
            values.insert(k, np.zeros(2))
            for nb in ([k + 1] if j + 1 < n else []) + ([k + n] if i + 1 < n else []):
                graph.add(gtsam.BetweenFactorVector(k, nb, rng.normal(size=2), noise))
    return graph, values


@pytest.mark.parametrize("multigrid", [None, "jacobi"])
def test_linear_grid_exact_solution_in_fewer_iterations(multigrid: str | None) -> None:
    """On a linear system the outer loop's answer is GTSAM's (its Gauss-Newton step from
    the initial values is exact); the subspace step gets there in fewer GBP iterations
    than GBP and the coarse correction alone (measured: 2,596 -> 360 GBP iterations
    without a coarse correction, 244 -> 160 with the V-cycle)."""
    g, v = _linear_grid()
    exact = gtsam.GaussNewtonOptimizer(g, v).optimize()
    its = {}
    for depth in (0, 4):
        cfg = GBPLMConfig(subspace=depth, multigrid=multigrid, initialise=False)
        r = solve_gbp_lm(g, v, cfg)
        assert r.converged, (depth, r.reason)
        assert max_gap(r.values, exact) < 1e-6, depth
        its[depth] = r.iterations
    assert its[4] < its[0], its


@pytest.mark.parametrize("bad", [-1, True, 1.5, "4"])
def test_a_bad_subspace_depth_is_refused(bad: object) -> None:
    with pytest.raises(ValueError, match="subspace="):
        GBPLMConfig(subspace=bad)  # type: ignore[arg-type]


def test_verbose_prints_the_per_linear_solve_log(capsys) -> None:  # type: ignore[no-untyped-def]
    """One line per linear solve with what decides the outer loop's rate: λ, the forcing
    term, the GBP iterations of that solve, the residual reached against the one asked,
    the error before and after, accepted or rejected (the history agrees)."""
    g, v = spherical_sfm()
    r = solve_gbp_lm(g, v, GBPLMConfig(verbose=True, max_iterations=300, initialise=False))
    lines = [ln for ln in capsys.readouterr().out.splitlines() if " lin " in ln]
    solves = [ln for ln in lines if "diverged" not in ln]
    assert len(solves) == len(r.history) >= 2
    for ln, h in zip(solves, r.history, strict=True):
        for word in ("λ", "forcing", "GBP its", "of the gradient (asked", "error"):
            assert word in ln, ln
        assert ln.endswith(("accepted", "rejected")), ln
        assert f"-> {h.error:.6e}" in ln, (ln, h.error)
    its = [int(ln.split("GBP its")[1].split("(")[0]) for ln in solves]
    assert sum(its) == r.iterations
