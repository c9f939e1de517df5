"""LM with kind factors evaluated in batches equals LM through their CustomFactors."""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
from gbp_graphs import RangeKind, X, max_gap, range_graph

from gbp_gtsam.factors import DynamicsFactor, PoseFactor
from gbp_gtsam.solvers import LMConfig, solve_lm


@dataclass(frozen=True)
class _HuberRange(RangeKind):
    robust: tuple = ("huber", 1.0)


def test_batched_kinds_give_the_same_optimum_and_history():
    g, v = range_graph()
    g.add(_HuberRange().custom_factor([gtsam.symbol("a", 1), X(3)], r=25.0))  # robust outlier
    a = solve_lm(g, v, LMConfig(batched_kinds=True))
    b = solve_lm(g, v, LMConfig(batched_kinds=False))
    assert max_gap(a.values, b.values) < 1e-10
    np.testing.assert_allclose(
        [h.error for h in a.history], [h.error for h in b.history], rtol=1e-10
    )


def test_batched_planning_chain_with_anchors():
    pose, dyn = PoseFactor(), DynamicsFactor(sigma=0.1)
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    start, goal = np.array([0.0, 0.0, 1.0, 0.0]), np.array([5.0, 2.0, 1.0, 0.0])
    g.add(pose.custom_factor([X(0)], target=start))
    g.add(pose.custom_factor([X(6)], target=goal))
    for k in range(7):
        v.insert(X(k), np.zeros(4))
        if k < 6:
            g.add(dyn.custom_factor([X(k), X(k + 1)], dt=0.5))
    a = solve_lm(g, v, LMConfig(batched_kinds=True))
    b = solve_lm(g, v, LMConfig(batched_kinds=False))
    assert max_gap(a.values, b.values) < 1e-9
    np.testing.assert_allclose(a.values.atVector(X(6)), goal, atol=1e-9)
