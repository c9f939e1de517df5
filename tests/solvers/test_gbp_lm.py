"""solve_gbp_lm (GBP inside damped Gauss-Newton) and solve_gbp's named endings on small
versions of GTSAM's benchmark graphs (slam_graphs.py), against the tight solve_lm."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import gtsam
import numpy as np
import pytest
from slam_graphs import imu, max_gap, pose2_walk, pose3_loop

from gbp_gtsam.factors import FactorKind
from gbp_gtsam.solvers import GBPConfig, LMConfig, jacobian_check, solve_gbp, solve_lm
from gbp_gtsam.solvers.jacobian_check import JacobianMismatchWarning, check_jacobians
from gbp_gtsam.solvers.outer import GBPLMConfig, solve_gbp_lm

TIGHT = LMConfig(marginals=False)


def _reference(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values) -> gtsam.Values:
    lm = solve_lm(graph, values, TIGHT)
    assert lm.converged, lm.reason
    return lm.values


@pytest.mark.parametrize("multigrid", ["jacobi", "exact", None])
def test_pose2_walk_reaches_lm_optimum(multigrid: str | None) -> None:
    g, v = pose2_walk()
    ref = _reference(g, v)
    r = solve_gbp_lm(g, v, GBPLMConfig(multigrid=multigrid))
    assert r.converged, r.reason
    assert max_gap(r.values, ref) < 1e-6
    assert g.error(r.values) == pytest.approx(g.error(ref), rel=1e-9)


def test_pose3_loop_reaches_lm_optimum_both_solvers() -> None:
    g, v = pose3_loop()
    ref = _reference(g, v)
    for r in (solve_gbp_lm(g, v, GBPLMConfig(multigrid="jacobi")), solve_gbp(g, v)):
        assert r.converged, r.reason
        assert max_gap(r.values, ref) < 1e-6


@pytest.mark.parametrize("build", [pose2_walk, pose3_loop, imu], ids=["walk", "pose3", "imu"])
def test_started_at_the_optimum_gbp_lm_returns_it(build) -> None:  # type: ignore[no-untyped-def]
    g, v = build()
    ref = _reference(g, v)
    r = solve_gbp_lm(g, ref, GBPLMConfig(multigrid="jacobi"))
    assert r.converged, r.reason
    assert max_gap(r.values, ref) < 1e-6
    assert g.error(r.values) <= g.error(ref) * (1 + 1e-9)


def test_imu_plain_gbp_names_the_variables_messages_cannot_reach() -> None:
    g, v = imu()
    r = solve_gbp(g, v)
    assert not r.converged
    assert "local messages cannot start" in r.reason
    assert "fixed point" in r.reason  # (it is one: of the messages that could start)
    # the bias is uninformed and named as the way out; so is the outer-loop solver
    for text in ("b0", "a prior on b0", "solve_gbp_lm", "identifiable"):
        assert text in r.reason, r.reason
    # the prior-anchored first state is not among the uninformed
    uninformed = r.reason.split("uninformed (")[1].split(")")[0]
    assert "x0" not in uninformed.split(", ") and "v0" not in uninformed.split(", ")


@pytest.mark.parametrize("subspace", [0, 4])
def test_imu_gbp_lm_descends_and_does_not_claim_convergence(subspace: int) -> None:
    """Measured limit: GBP on the IMU Gauss-Newton systems diverges below λ ≈ 1e-4, so the
    outer loop crawls (5 % per linearization); it must say it stopped, not converged.
    With the subspace step (the default) the first 700 iterations diverge once, under
    message damping 0.5, and λ is not yet held (it is later in the solve)."""
    g, v = imu()
    f0 = g.error(v)
    cfg = GBPLMConfig(max_iterations=700, multigrid="jacobi", subspace=subspace)
    r = solve_gbp_lm(g, v, cfg)
    assert not r.converged
    assert r.reason.startswith("max_iterations (700)")
    # the reason says why: the rate it was still falling at, and the λ held after GBP
    # diverged below it (the outer loop's own record, checked against its history)
    assert "% per linearization over the last" in r.reason, r.reason
    assert "GBP diverged on the linearised system" in r.reason, r.reason
    if subspace:
        assert "message damping up to 0.5)" in r.reason, r.reason
    else:
        assert "then λ held at 0.0001 or above" in r.reason, r.reason
    assert g.error(r.values) < 1e-4 * f0
    ref = _reference(g, v)
    assert g.error(r.values) > g.error(ref)  # (not at the optimum: the test is honest)


def test_divergence_is_named_diverged_without_numpy_warnings() -> None:
    """GTSAM's ImuFactorExample with a prior on the bias: plain GBP's precisions overflow."""
    g, v = imu(seconds=12, bias_prior=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        r = solve_gbp(g, v, GBPConfig(max_iterations=1000))
    assert not r.converged
    assert r.reason.startswith("diverged at iteration"), r.reason
    assert "overflowing" in r.reason and "fixed point" not in r.reason
    assert "solve_gbp_lm" in r.reason


def test_relinearize_never_says_it_is_the_linearised_models_optimum() -> None:
    g, v = pose2_walk()
    r = solve_gbp(g, v, GBPConfig(relinearize="never", max_iterations=2000))
    assert r.converged
    assert "linearised once at the initial values" in r.reason
    assert "not of the nonlinear graph" in r.reason
    assert g.error(r.values) > g.error(_reference(g, v)) * 1.01  # it really is not


def _example_prefix(
    tmp_path: Path, poses: int = 12
) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """The first poses of GTSAM's example.graph with their BearingRange landmarks, read by
    load2D (which stores the landmarks as fixed-size Point2), a prior on pose 0."""
    lines = Path(gtsam.findExampleDataFile("example.graph")).read_text().splitlines()
    keep = []
    for line in lines:
        f = line.split()
        if f[0] == "VERTEX2" and int(f[1]) < poses:
            keep.append(line)
        elif f[0] == "EDGE2" and max(int(f[1]), int(f[2])) < poses:
            keep.append(line)
        elif f[0] == "BR" and int(f[1]) < poses:
            keep.append(line)
    path = tmp_path / "prefix.graph"
    path.write_text("\n".join(keep) + "\n")
    g, v = gtsam.load2D(str(path))
    g.add(gtsam.PriorFactorPose2(0, v.atPose2(0), gtsam.noiseModel.Isotropic.Sigma(3, 1e-3)))
    return g, v


def test_load2d_point2_landmarks_batched_and_handed_back_as_point2(tmp_path: Path) -> None:
    from gbp_gtsam.solvers.graph import analyse

    g, v = _example_prefix(tmp_path)
    variables, groups = analyse(g, v)
    assert variables.fixed  # the landmarks, stored as fixed-size Point2
    assert all(gr.kind is not None for gr in groups)  # every factor batched
    ref = _reference(g, v)
    r = solve_gbp_lm(g, v, GBPLMConfig(multigrid="jacobi"))
    assert r.converged, r.reason
    assert max_gap(r.values, ref) < 1e-6
    for k in variables.fixed:
        r.values.atPoint2(k)  # the type they came in


def test_lm_stop_rule_gtsam_stops_where_gtsam_does() -> None:
    g, v = pose2_walk()
    opt = gtsam.LevenbergMarquardtOptimizer(g, v, gtsam.LevenbergMarquardtParams())
    gt = opt.optimize()
    loose = solve_lm(g, v, LMConfig(marginals=False, stop="gtsam"))
    tight = solve_lm(g, v, TIGHT)
    assert loose.iterations <= tight.iterations
    assert loose.iterations == opt.iterations()
    assert g.error(loose.values) == pytest.approx(g.error(gt), rel=1e-5)
    with pytest.raises(ValueError, match="stop must be"):
        LMConfig(stop="loose")  # type: ignore[arg-type]


@dataclass(frozen=True)
class _Counting(FactorKind):
    """x - 1 with a wrong-sign Jacobian; counts its error evaluations."""

    name = "counting-test"
    dims = (1,)
    residual_dim = 1
    calls = 0

    def error(self, xs, params):  # type: ignore[no-untyped-def]
        type(self).calls += 1
        x = xs[0]
        return x - 1.0, (-np.ones((x.shape[0], 1, 1)),)

    def information(self, params, batch):  # type: ignore[no-untyped-def]
        return np.ones((batch, 1, 1))


def test_jacobian_check_samples_a_kind_once_per_process(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(jacobian_check, "_CHECKED", {})
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    kind = _Counting()  # one kind for all 50 factors
    for i in range(50):
        g.add(kind.custom_factor([i]))
        v.insert(i, np.zeros(1))
    _Counting.calls = 0
    with pytest.warns(JacobianMismatchWarning):
        first = check_jacobians(g, v)
    assert len(first) == jacobian_check.PER_KIND  # the sampled ones, all wrong
    assert 0 < _Counting.calls <= 4 * jacobian_check.PER_KIND  # not 50 factors' worth
    _Counting.calls = 0
    with pytest.warns(JacobianMismatchWarning):
        again = check_jacobians(g, v)
    assert _Counting.calls == 0  # known from the first check
    assert [m.index for m in again] == [0]  # reported again, on its first factor


def test_budget_note_reports_the_rate_the_held_lambda_and_unsettled_solves() -> None:
    """The words appended to a budget-exhausted ending, from a hand-made record: errors
    100 -> 80 -> 64 fall 20 % per linearization."""
    from gbp_gtsam.solvers.endings import budget_note

    note = budget_note([100.0, 80.0, 64.0], 1e-4, 3, 0.75, 2, 200)
    assert "falling 20 % per linearization over the last 2" in note
    assert "diverged on the linearised system 3 times" in note
    assert "message damping up to 0.75, then λ held at 0.0001 or above" in note
    assert "the last 2 linear solves did not settle in 200 GBP iterations" in note
    assert budget_note([5.0], 0.0, 0, 0.0, 0, 200) == ""  # nothing to say


def test_max_seconds_binds_the_initialisations_linear_solves() -> None:
    """``solve_linear`` (the rotation-first initialisation's systems) counts the budget
    from the caller's start ``t0``: with it spent, no GBP iteration; without ``t0`` its
    own clock, and it solves (on w10000 the initialisation took 139 s of a 60 s budget)."""
    import time

    from gbp_gtsam.solvers import analyse
    from gbp_gtsam.solvers.outer import solve_linear

    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    noise = gtsam.noiseModel.Isotropic.Sigma(2, 0.5)
    graph.add(gtsam.PriorFactorVector(0, np.zeros(2), noise))
    for i in range(1, 6):
        graph.add(gtsam.BetweenFactorVector(i - 1, i, np.array([1.0, 0.5]), noise))
    for i in range(6):
        values.insert(i, np.zeros(2))
    variables, groups = analyse(graph, values)
    config = GBPLMConfig(max_seconds=5.0, init_tolerance=1e-10)
    means, its, settled = solve_linear(variables, groups, config, t0=time.perf_counter() - 10)
    assert its == 0 and not settled
    means, its, settled = solve_linear(variables, groups, config)
    assert its > 0 and settled
    np.testing.assert_allclose(means, np.arange(6)[:, None] * [1.0, 0.5], atol=1e-8)


def test_a_budget_spent_in_the_initialisation_is_named() -> None:
    """With no time for the rotation-first initialisation's linear solves, the ending says
    so and names the option that skips it; with time, no such words."""
    g, v = pose2_walk()
    r = solve_gbp_lm(g, v, GBPLMConfig(max_seconds=0.0))
    assert r.reason.startswith("max_seconds (0 s) reached"), r.reason
    assert "the rotation-first initialisation did not settle in it" in r.reason
    assert "0 + 0 GBP iterations" in r.reason and "initialise=False skips it" in r.reason
    r = solve_gbp_lm(g, v, GBPLMConfig(max_seconds=0.0, initialise=False))
    assert "initialisation" not in r.reason


def test_max_seconds_binds_inside_a_linear_solve(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A clock that advances 10 ms per reading: a 1 s budget stops the solve within about
    100 GBP iterations, though its first linear solve alone needs more (on w10000 a
    200-iteration solve ran 12–25 s past a 60 s budget)."""
    import itertools

    from gbp_gtsam.solvers import outer

    g, v = gtsam.load2D(gtsam.findExampleDataFile("w100.graph"))
    g.add(gtsam.PriorFactorPose2(0, v.atPose2(0), gtsam.noiseModel.Isotropic.Sigma(3, 1e-3)))
    base = dict(initialise=False, multigrid=None, inner_iterations=1000)
    unbounded = solve_gbp_lm(g, v, GBPLMConfig(max_iterations=150, **base))
    assert unbounded.iterations == 150 and not unbounded.converged  # (it needs more)
    clock = itertools.count(0.0, 0.01)
    monkeypatch.setattr(outer.time, "perf_counter", lambda: next(clock))
    r = solve_gbp_lm(g, v, GBPLMConfig(max_seconds=1.0, **base))
    assert r.reason.startswith("max_seconds (1 s) reached"), r.reason
    assert r.iterations <= 100
