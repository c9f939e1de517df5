"""Linear factors are linearised once, whatever the relinearisation policy says."""

from __future__ import annotations

from collections import Counter

import gtsam
import numpy as np
import pytest
from gbp_graphs import BetweenKind, loopy_grid, max_gap, pose2_loop

from gbp_gtsam.solvers import EngineOptions, GBPEngine, analyse, solve_lm


def _counting(engine: GBPEngine) -> Counter:
    """Count, per group label, the factor rows the engine linearizes."""
    counts: Counter = Counter()
    inner = engine._linearize

    def counted(gs, rows):
        counts[gs.g.label] += int(np.size(rows))
        return inner(gs, rows)

    engine._linearize = counted
    return counts


def _vector_graph(kind: bool):
    g, v = loopy_grid(4, 4, kind=kind)
    return g, v


@pytest.mark.parametrize("translate", [True, False], ids=["translated", "per-factor"])
@pytest.mark.parametrize("policy", ["always", "threshold", "never"])
def test_gtsam_vector_factors_are_linearised_once(translate, policy):
    g, v = _vector_graph(kind=False)  # PriorFactorVector + BetweenFactorVector only
    variables, groups = analyse(g, v, translate=translate)
    assert all(x.linear for x in groups)
    engine = GBPEngine(variables, groups, EngineOptions(relinearize=policy))
    counts = _counting(engine)
    for t in range(120):
        engine.iterate(relinearize_all=(t % 5 == 4))  # even when told to relinearise all
    assert sum(counts.values()) == g.size()
    assert max_gap(engine.values(), solve_lm(g, v).values) < 1e-6


def test_kind_flagged_linear_is_linearised_once_and_a_nonlinear_one_every_update():
    g, v = _vector_graph(kind=True)  # BetweenKind (linear = True) + GTSAM priors
    variables, groups = analyse(g, v)
    engine = GBPEngine(variables, groups, EngineOptions(relinearize="always"))
    counts = _counting(engine)
    for _ in range(20):
        engine.iterate()
    n_between = sum(x.size for x in groups if x.kind == BetweenKind(d=2, sigma=0.3))
    assert counts[BetweenKind.name] == n_between
    # a Pose2 graph's factors are nonlinear: relinearised at every update under "always"
    g2, v2 = pose2_loop()
    variables, groups = analyse(g2, v2)
    assert not any(x.linear for x in groups)
    engine = GBPEngine(variables, groups, EngineOptions(relinearize="always"))
    counts = _counting(engine)
    for _ in range(20):
        engine.iterate()
    assert sum(counts.values()) == 20 * g2.size()


def test_robust_vector_factor_is_not_linear():
    """Its weights move with the residual: it is relinearised as the policy says."""
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    huber = gtsam.noiseModel.Robust.Create(
        gtsam.noiseModel.mEstimator.Huber.Create(1.0), gtsam.noiseModel.Isotropic.Sigma(2, 0.5)
    )
    g.add(gtsam.PriorFactorVector(1, np.zeros(2), gtsam.noiseModel.Isotropic.Sigma(2, 1.0)))
    g.add(gtsam.BetweenFactorVector(1, 2, np.ones(2), huber))
    v.insert(1, np.zeros(2))
    v.insert(2, np.array([4.0, -3.0]))
    for translate in (True, False):
        _, groups = analyse(g, v, translate=translate)
        robust = [x for x in groups if x.size and "Between" in x.label]
        assert robust and not robust[0].linear
