"""Tests of :func:`compare` with hand-computed numbers."""

from __future__ import annotations

import json
import math

import gtsam
import numpy as np
import pytest

from gbp_gtsam.solvers import Comparison, IterationRecord, LMConfig, SolveResult, compare, solve_lm


def X(i: int) -> int:
    return gtsam.symbol("x", i)


def _result(
    values: gtsam.Values,
    covariances: dict[int, np.ndarray] | None = None,
    final_error: float | None = None,
    solver: str = "test",
) -> SolveResult:
    history = [] if final_error is None else [IterationRecord(1, final_error, 0.0)]
    return SolveResult(
        values=values,
        history=history,
        iterations=len(history),
        wall_time=0.0,
        converged=True,
        solver=solver,
        covariances=dict(covariances or {}),
    )


def _two_vectors(x0: np.ndarray, x1: np.ndarray) -> gtsam.Values:
    values = gtsam.Values()
    values.insert(X(0), np.asarray(x0, dtype=float))
    values.insert(X(1), np.asarray(x1, dtype=float))
    return values


def test_identical_results_give_zeros_and_unit_ratios() -> None:
    values = _two_vectors([1.0, 2.0], [3.0, 4.0])
    cov = {X(0): np.diag([1.0, 2.0]), X(1): np.eye(2) * 0.5}
    a = _result(values, cov, final_error=1.5)
    cmp = compare(a, a)
    assert cmp.max_mean_difference == 0.0 and cmp.rms_mean_difference == 0.0
    assert cmp.variance_ratios == ((1.0, 1.0), (1.0, 1.0))
    assert (cmp.variance_ratio_min, cmp.variance_ratio_median, cmp.variance_ratio_max) == (1, 1, 1)
    assert cmp.cost_gap == 0.0


def test_known_offsets_give_known_numbers() -> None:
    reference = _result(
        _two_vectors([0.0, 0.0], [1.0, 1.0]),
        {X(0): np.diag([1.0, 2.0]), X(1): np.eye(2)},
        final_error=0.0,
        solver="lm",
    )
    result = _result(
        _two_vectors([3.0, 4.0], [1.0, 1.0]),
        {X(0): np.diag([2.0, 1.0]), X(1): 4.0 * np.eye(2)},
        final_error=7.0,
        solver="gbp",
    )
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorVector(X(0), np.zeros(2), gtsam.noiseModel.Isotropic.Sigma(2, 1.0)))

    cmp = compare(result, reference, graph)
    assert cmp.keys == (X(0), X(1))
    assert cmp.mean_differences == pytest.approx((5.0, 0.0))
    assert cmp.max_mean_difference == pytest.approx(5.0)
    assert cmp.rms_mean_difference == pytest.approx(math.sqrt(25.0 / 2.0))
    assert cmp.worst_key == X(0)
    assert cmp.variance_ratios == ((2.0, 0.5), (4.0, 4.0))
    assert cmp.variance_ratio_min == 0.5
    assert cmp.variance_ratio_median == pytest.approx(3.0)  # median of 0.5, 2, 4, 4
    assert cmp.variance_ratio_max == 4.0
    assert cmp.result_cost == pytest.approx(12.5)  # 0.5 * |(3, 4)|^2
    assert cmp.reference_cost == 0.0 and cmp.cost_gap == pytest.approx(12.5)

    without_graph = compare(result, reference)  # from the final errors instead
    assert without_graph.cost_gap == pytest.approx(7.0)

    only_x1 = compare(result, reference, keys=[X(1)])
    assert only_x1.keys == (X(1),) and only_x1.max_mean_difference == 0.0


def test_pose_offset_is_measured_in_the_tangent_space() -> None:
    ref, res = gtsam.Values(), gtsam.Values()
    ref.insert(X(0), gtsam.Pose2(1.0, 2.0, 0.5))
    res.insert(X(0), gtsam.Pose2(1.0, 2.0, 0.5).compose(gtsam.Pose2(0.3, -0.4, 0.0)))
    cmp = compare(_result(res), _result(ref), variances=True)
    assert cmp.max_mean_difference == pytest.approx(0.5)  # |(0.3, -0.4, 0)|, local frame
    assert cmp.variance_ratios is None and math.isnan(cmp.variance_ratio_median)


def test_zero_reference_variance() -> None:
    values = _two_vectors([0.0], [0.0])
    ref = _result(values, {X(0): np.zeros((1, 1)), X(1): np.zeros((1, 1))})
    res = _result(values, {X(0): np.zeros((1, 1)), X(1): np.ones((1, 1))})
    assert compare(res, ref).variance_ratios == ((1.0,), (math.inf,))


def test_table_and_dict() -> None:
    reference = _result(_two_vectors([0.0, 0.0], [1.0, 1.0]), {X(0): np.eye(2), X(1): np.eye(2)})
    result = _result(_two_vectors([3.0, 4.0], [1.0, 1.5]), {X(0): np.eye(2), X(1): 2 * np.eye(2)})
    cmp = compare(result, reference)
    text = str(cmp)
    assert text == cmp.table()
    assert "x0" in text and "x1" in text and "5.000e+00" in text
    rows = text.split("\n\n")[1].splitlines()
    assert len(rows) == 3 and len({len(r) for r in rows}) == 1  # header + 2 aligned rows
    short = cmp.table(max_rows=1)
    assert "x0" in short.split("\n\n")[1] and "x1" not in short.split("\n\n")[1].splitlines()[1]
    assert "1 keys with smaller differences not shown" in short

    data = cmp.to_dict()
    decoded = json.loads(json.dumps(data, allow_nan=False))
    assert decoded["max_mean_difference"] == pytest.approx(5.0)
    assert decoded["keys"]["x1"]["variance_ratio"] == [2.0, 2.0]
    assert decoded["worst_key"] == "x0"
    assert decoded["cost_gap"] is None  # no graph and no history: nan -> None


def test_mismatched_keys_are_named() -> None:
    a = _result(_two_vectors([0.0], [0.0]))
    b = gtsam.Values()
    b.insert(X(0), np.zeros(1))
    b.insert(gtsam.symbol("l", 2), np.zeros(1))
    with pytest.raises(ValueError, match=r"only in reference \[x1\], only in result \[l2\]"):
        compare(_result(b), a)


def test_compare_lm_methods_on_pose2_loop(lm_builders) -> None:
    problem = lm_builders.pose2_loop()
    reference = solve_lm(problem.graph, problem.initial)
    other = solve_lm(problem.graph, problem.initial, LMConfig(method="gtsam"))
    cmp = compare(other, reference, problem.graph)
    assert isinstance(cmp, Comparison)
    assert cmp.max_mean_difference < 1e-8
    assert abs(cmp.cost_gap) < 1e-10
    assert cmp.variance_ratio_min == pytest.approx(1.0, abs=1e-6)
    assert cmp.variance_ratio_max == pytest.approx(1.0, abs=1e-6)
    # the initial guess is worse than the optimum: a positive cost gap
    start = _result(problem.initial)
    assert compare(start, reference, problem.graph, variances=False).cost_gap > 0
