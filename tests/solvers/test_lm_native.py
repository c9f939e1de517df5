"""``solve_lm(stop="gtsam")`` on graphs of GTSAM's own factors runs GTSAM's ``iterate()``.

Checked against GTSAM's optimiser itself (its iterates, error by error), against the
Python loop (the same optimum), and on the cases built to break the delegation: a prior
so weak (σ = 1e15) that GTSAM's λ search cannot decrease the error, a graph holding a
``CustomFactor`` (which must keep the Python loop), and a linearisation that goes
non-finite.
"""

from __future__ import annotations

import dataclasses

import gtsam
import numpy as np
import pytest

from gbp_gtsam.solvers import LMConfig, solve_lm


def _pose3_example() -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """GTSAM's ``pose3example.txt`` (5 poses, a loop) with a prior on its first pose."""
    graph, values = gtsam.readG2o(gtsam.findExampleDataFile("pose3example.txt"), True)
    first = int(min(values.keys()))
    noise = gtsam.noiseModel.Isotropic.Sigma(6, 1e-3)
    graph.add(gtsam.PriorFactorPose3(first, values.atPose3(first), noise))
    return graph, values


def _gtsam_iterates(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values) -> list[float]:
    """The error after each ``iterate()`` of GTSAM's optimiser with its default params,
    stopped by GTSAM's own rule (``optimize()``'s loop written out)."""
    opt = gtsam.LevenbergMarquardtOptimizer(graph, values, gtsam.LevenbergMarquardtParams())
    errors, before = [], graph.error(values)
    while True:
        opt.iterate()
        after = opt.error()
        if after >= before:
            break
        errors.append(after)
        if before - after <= 1e-5 * before or before - after <= 1e-5:
            break
        before = after
    return errors


@pytest.mark.parametrize("problem", ["pose2-loop", "noise-free-loop", "pose3example"])
def test_gtsam_stop_follows_gtsams_iterates_to_its_optimum(lm_builders, problem: str) -> None:
    """(The noise-free loop's optimum is 0: GTSAM stops once a step gains at most 1e-5,
    where the tight rule's "and less than half the error" would go on.)"""
    if problem != "pose3example":
        p = lm_builders.pose2_loop(noise=0.0 if problem == "noise-free-loop" else 0.05)
        graph, initial = p.graph, p.initial
    else:
        graph, initial = _pose3_example()
    native = solve_lm(graph, initial, LMConfig(stop="gtsam", marginals=False))
    errors = _gtsam_iterates(graph, initial)
    assert len(errors) >= 2  # (a case where the iterates can differ at all)
    assert [h.error for h in native.history] == pytest.approx(errors, rel=1e-12)
    reference = gtsam.LevenbergMarquardtOptimizer(graph, initial).optimize()
    assert np.abs(reference.localCoordinates(native.values).vector()).max() < 1e-12
    assert native.converged and native.iterations == len(errors)
    # the Python loop with the same stop rule (relative decrease 1e-5) lands within that
    # rule's tolerance of it (they take different λ paths: extrapolation, λ restarts)
    python = solve_lm(
        graph, initial, LMConfig(stop="gtsam", native_iterations=False, marginals=False)
    )
    assert python.final_error == pytest.approx(native.final_error, rel=1e-5)
    # (GTSAM's rule stops 3e-3 from the tight optimum on pose3example's weak directions,
    # but within its relative tolerance of the tight optimum's error)
    tight = solve_lm(graph, initial, LMConfig(marginals=False))
    assert native.final_error <= tight.final_error * (1 + 1e-5) + 1e-5


def test_step_gtsam_cannot_find_is_taken_by_the_python_search() -> None:
    """σ = 1e15 (information 1e-30): λ = 1e-5 dwarfs it, GTSAM's own search never
    decreases the error; the Python search's Gauss–Newton test must still solve it."""
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(gtsam.PriorFactorVector(1, np.ones(2), gtsam.noiseModel.Isotropic.Sigma(2, 1e15)))
    values.insert(1, np.zeros(2))
    stuck = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
    assert np.abs(stuck.atVector(1) - 1.0).max() > 0.5  # GTSAM's optimiser alone stays
    result = solve_lm(graph, values, LMConfig(stop="gtsam"))
    assert result.converged
    np.testing.assert_allclose(result.values.atVector(1), [1.0, 1.0], atol=1e-9)


def _offset(this: gtsam.CustomFactor, values: gtsam.Values, H: list[np.ndarray] | None):
    x = values.atVector(this.keys()[0])
    if H is not None:
        H[0] = np.eye(2)
    return x - np.array([3.0, -1.0])


def test_graphs_with_a_custom_factor_keep_the_python_loop(
    lm_builders, capsys: pytest.CaptureFixture[str]
) -> None:
    p = lm_builders.pose2_loop()
    solve_lm(p.graph, p.initial, LMConfig(stop="gtsam", verbose=True, marginals=False))
    assert "(GTSAM iterate)" in capsys.readouterr().out
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(2, 0.5), [7], _offset))
    values.insert(7, np.zeros(2))
    result = solve_lm(graph, values, LMConfig(stop="gtsam", verbose=True, marginals=False))
    assert "(GTSAM iterate)" not in capsys.readouterr().out
    np.testing.assert_allclose(result.values.atVector(7), [3.0, -1.0], atol=1e-9)


def test_a_linearisation_gone_non_finite_is_named_on_the_native_path() -> None:
    """A range factor between two points at the same place: its Jacobian is 0/0."""
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    sigma = gtsam.noiseModel.Isotropic.Sigma(2, 0.1)
    graph.add(gtsam.PriorFactorPoint2(1, np.zeros(2), sigma))
    graph.add(gtsam.RangeFactor2(1, 2, 1.0, gtsam.noiseModel.Isotropic.Sigma(1, 0.1)))
    values.insert(1, np.zeros(2))
    values.insert(2, np.zeros(2))
    try:
        result = solve_lm(graph, values, LMConfig(stop="gtsam", check_information=False))
    except ValueError as exc:  # a named ending, never a RuntimeError from GTSAM
        assert "non-finite" in str(exc) or "singular" in str(exc)
    else:
        assert np.all(np.isfinite(result.values.atVector(2)))
        assert result.final_error <= graph.error(values)


def test_diagonal_damping_with_other_clamps_keeps_the_python_loop(
    lm_builders, capsys: pytest.CaptureFixture[str]
) -> None:
    """GTSAM's parameters fix the diagonal clamps at 1e-6 and 1e32: other clamps cannot be
    handed to its iterate(), so the Python loop (which applies them) must run, to the
    same optimum as GTSAM's own diagonal damping reaches."""
    p = lm_builders.pose2_loop()
    gtsam_clamps = LMConfig(stop="gtsam", diagonal_damping=True, verbose=True, marginals=False)
    native = solve_lm(p.graph, p.initial, gtsam_clamps)
    assert "(GTSAM iterate)" in capsys.readouterr().out
    other = dataclasses.replace(gtsam_clamps, min_diagonal=1e-3)
    python = solve_lm(p.graph, p.initial, other)
    assert "(GTSAM iterate)" not in capsys.readouterr().out
    assert python.final_error == pytest.approx(native.final_error, rel=1e-5)
