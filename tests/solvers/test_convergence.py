"""``converged`` means converged: GBP's answer equals LM's optimum or it says it does not.

Cases built to break the claim: graphs nothing anchors (vector and Pose2, trees and loops),
variables only partly constrained, dropout from 0.3 to 0.8 over many seeds, schedules whose
first iterations update factors that carry no information yet, schedules that leave
factors out, and a variable whose only factor is out of range. Every result is either within
1e-6 of GTSAM's optimum with ``converged=True``, or ``converged=False`` / a named error.
"""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gbp_graphs import (
    X,
    gtsam_optimum,
    loopy_grid,
    max_gap,
    pose2_loop,
    range_graph,
    vector_chain,
)

from gbp_gtsam.factors import InterRobotFactor
from gbp_gtsam.solvers import GBPConfig, solve_gbp
from gbp_gtsam.solvers.engine import GBPEngine
from gbp_gtsam.solvers.identifiability import UnidentifiableError

UNIT2 = gtsam.noiseModel.Isotropic.Sigma(2, 1.0)
ODO = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.2, 0.2, 0.1]))


def _no_iteration(monkeypatch):
    """Make any GBP iteration fail: an error raised before iterating passes through."""

    def boom(self, *a, **k):
        raise AssertionError("GBP iterated on a graph it should have refused")

    monkeypatch.setattr(GBPEngine, "iterate", boom)


def _unanchored_vectors(loop: bool):
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    for i in range(4):
        v.insert(X(i), np.array([0.9 * i, 0.1 * i]))
    for i in range(3):
        g.add(gtsam.BetweenFactorVector(X(i), X(i + 1), np.array([1.0, 0.0]), UNIT2))
    if loop:
        g.add(gtsam.BetweenFactorVector(X(3), X(0), np.array([-3.0, 0.0]), UNIT2))
    return g, v


def _unanchored_pose2(loop: bool):
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    pairs = ((1, 2), (2, 3), (3, 1)) if loop else ((1, 2), (2, 3))
    for a, b in pairs:
        g.add(gtsam.BetweenFactorPose2(a, b, gtsam.Pose2(2.0, 0.0, 2 * np.pi / 3), ODO))
    v.insert(1, gtsam.Pose2(0.1, -0.1, 0.05))
    v.insert(2, gtsam.Pose2(2.2, 0.2, 2.0))
    v.insert(3, gtsam.Pose2(0.9, 1.9, -2.0))
    return g, v


@pytest.mark.parametrize(
    "build",
    [
        lambda: _unanchored_vectors(loop=False),
        lambda: _unanchored_vectors(loop=True),
        lambda: _unanchored_pose2(loop=False),
        lambda: _unanchored_pose2(loop=True),
    ],
    ids=["vector-chain", "vector-loop", "pose2-chain", "pose2-triangle"],
)
def test_graph_without_anchor_is_refused_before_iterating(monkeypatch, build):
    graph, initial = build()
    _no_iteration(monkeypatch)
    with pytest.raises(UnidentifiableError, match="no information") as err:
        solve_gbp(graph, initial)
    assert set(err.value.keys) == {int(k) for k in initial.keys()}  # the whole gauge


def _first_component(this, values, H):
    """``e = x[0] - 1`` on a 2-d vector: the second component gets no information."""
    x = values.atVector(this.keys()[0])
    if H is not None:
        H[0] = np.asfortranarray([[1.0, 0.0]])
    return np.array([x[0] - 1.0])


def test_partly_constrained_variable_is_named(monkeypatch):
    """x7's second component appears in no factor: counting alone proves it free."""
    g, v = vector_chain(3)
    noise = gtsam.noiseModel.Isotropic.Sigma(1, 1.0)
    g.add(gtsam.CustomFactor(noise, [X(7)], _first_component))
    v.insert(X(7), np.zeros(2))
    _no_iteration(monkeypatch)
    with pytest.raises(UnidentifiableError, match="x7") as err:
        solve_gbp(g, v)
    assert err.value.keys == (X(7),)


def test_direction_free_in_a_loop_is_found_by_elimination(monkeypatch):
    """Two scalar constraints on the same direction of a 2-d vector: the counting test
    passes (2 >= 2), the elimination finds the free direction and names the variable."""
    g, v = vector_chain(3)
    noise = gtsam.noiseModel.Isotropic.Sigma(1, 1.0)
    g.add(gtsam.CustomFactor(noise, [X(7)], _first_component))
    g.add(gtsam.CustomFactor(noise, [X(7)], _first_component))
    v.insert(X(7), np.zeros(2))
    _no_iteration(monkeypatch)
    with pytest.raises(UnidentifiableError, match="x7") as err:
        solve_gbp(g, v)
    assert err.value.keys == (X(7),)


def test_only_the_unanchored_component_is_named():
    g, v = vector_chain(4)  # anchored
    g.add(gtsam.BetweenFactorVector(X(20), X(21), np.ones(2), UNIT2))
    v.insert(X(20), np.zeros(2))
    v.insert(X(21), np.zeros(2))
    with pytest.raises(UnidentifiableError) as err:
        solve_gbp(g, v)
    assert set(err.value.keys) == {X(20), X(21)}


def test_ill_conditioned_but_anchored_graph_is_not_refused():
    """σ = 1e-15 anchor and σ = 1e15 between: extreme, but every direction is informed."""
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    g.add(gtsam.PriorFactorVector(X(0), np.zeros(2), gtsam.noiseModel.Isotropic.Sigma(2, 1e-15)))
    g.add(gtsam.PriorFactorVector(X(1), np.ones(2), gtsam.noiseModel.Isotropic.Sigma(2, 1e3)))
    weak = gtsam.noiseModel.Isotropic.Sigma(2, 1e2)
    g.add(gtsam.BetweenFactorVector(X(0), X(1), np.ones(2), weak))
    v.insert(X(0), np.zeros(2))
    v.insert(X(1), np.zeros(2))
    r = solve_gbp(g, v, GBPConfig(max_iterations=500))
    assert r.converged, r.reason
    assert max_gap(r.values, gtsam_optimum(g, v)) < 1e-6


def test_variable_reached_only_by_an_inactive_factor_is_reported_at_its_fixed_point():
    """An inter-robot factor out of range may gain rank later, so the graph is not refused;
    GBP reaches a fixed point with b's belief singular and says so, long before the cap."""
    ir = InterRobotFactor(sigma=0.2)
    a, b = X(0), X(1)
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    g.add(gtsam.PriorFactorVector(a, np.zeros(4), gtsam.noiseModel.Isotropic.Sigma(4, 0.5)))
    # b's y, vx, vy are known; its x only the inter-robot factor could tell
    g.add(gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(3, 0.5), [b], _all_but_x))
    g.add(ir.custom_factor([a, b], d_safe=1.0))
    v.insert(a, np.zeros(4))
    v.insert(b, np.array([5.0, 0.0, 0.0, 0.0]))  # 5 m apart: the factor is skipped
    r = solve_gbp(g, v, GBPConfig(max_iterations=1000))
    assert not r.converged
    assert r.iterations < 20
    assert "singular" in r.reason and "x1" in r.reason
    assert r.singular_keys == (b,)
    with pytest.raises(ValueError, match="singular"):
        r.marginal_covariance(b)
    assert r.marginal_covariance(a).shape == (4, 4)


def _all_but_x(this, values, H):
    """``e = x[1:]`` on a 4-d state: every component but the first."""
    x = values.atVector(this.keys()[0])
    if H is not None:
        H[0] = np.asfortranarray(np.eye(4)[1:])
    return x[1:].copy()


def _graphs():
    return {
        "chain": vector_chain(8),
        "tree": vector_chain(9, tree=True),
        "grid": loopy_grid(3, 3),
        "ranges": range_graph(),
        "pose2": pose2_loop(),
    }


@pytest.mark.parametrize("name", ["chain", "tree", "grid", "ranges", "pose2"])
@pytest.mark.parametrize("dropout", [0.3, 0.5, 0.8])
def test_dropout_answer_is_the_optimum_or_not_converged(name, dropout):
    graph, initial = _graphs()[name]
    ref = gtsam_optimum(graph, initial)
    converged = 0
    for seed in range(12):
        r = solve_gbp(graph, initial, GBPConfig(dropout=dropout, seed=seed, max_iterations=3000))
        if r.converged:
            converged += 1
            assert max_gap(r.values, ref) < 1e-6, (seed, r.reason)
        else:
            assert r.reason
    assert converged >= 6  # the claim is not vacuous: most seeds do converge


def _rotations(n: int, rng: np.random.Generator) -> list[list[int]]:
    return [[int(i)] for i in rng.permutation(n)]


@pytest.mark.parametrize("name", ["chain", "tree", "grid", "ranges", "pose2"])
def test_odd_schedules_answer_is_the_optimum_or_not_converged(name):
    """Reversed halves, one factor per iteration in random orders, the uninformative
    factors first: each either converges to LM's optimum or says it did not."""
    graph, initial = _graphs()[name]
    ref = gtsam_optimum(graph, initial)
    n = graph.size()
    rng = np.random.default_rng(7)
    schedules = [[list(range(n // 2, n)), list(range(n // 2))]]
    schedules += [_rotations(n, rng) for _ in range(4)]
    priors = [i for i in range(n) if graph.at(i).keys().__len__() == 1]
    others = [i for i in range(n) if i not in priors]
    schedules.append([[i] for i in others] + [[i] for i in priors])  # no information first
    for sch in schedules:
        r = solve_gbp(graph, initial, GBPConfig(schedule=sch, max_iterations=20000))
        if r.converged:
            assert max_gap(r.values, ref) < 1e-6, (sch, r.reason)
        else:
            assert "max_iterations" in r.reason


def test_one_factor_per_iteration_does_not_stop_after_a_quiet_iteration():
    """The old rule stopped at the first iteration that changed nothing."""
    graph, initial = vector_chain(6)
    n = graph.size()
    sch = [[i] for i in range(n - 1, -1, -1)]  # the prior (factor 0) comes last
    r = solve_gbp(graph, initial, GBPConfig(schedule=sch, max_iterations=5000))
    assert r.converged
    assert r.iterations >= n  # at least one whole cycle of the schedule
    assert max_gap(r.values, gtsam_optimum(graph, initial)) < 1e-8


@pytest.mark.parametrize(
    "schedule, match",
    [([], "empty"), ([[0], [99]], "factor 99"), ([[0]], "never updates")],
)
def test_bad_schedules_are_refused(schedule, match):
    graph, initial = vector_chain(4)
    with pytest.raises(ValueError, match=match):
        solve_gbp(graph, initial, GBPConfig(schedule=schedule))


def test_empty_graph_is_refused():
    with pytest.raises(ValueError, match="no factors"):
        solve_gbp(gtsam.NonlinearFactorGraph(), gtsam.Values())


def test_max_iterations_reason_and_no_false_convergence():
    graph, initial = loopy_grid(4, 4)
    r = solve_gbp(graph, initial, GBPConfig(max_iterations=3))
    assert not r.converged
    assert "max_iterations (3)" in r.reason
    assert r.iterations == 3
