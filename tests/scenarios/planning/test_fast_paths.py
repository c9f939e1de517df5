"""The planner's fast paths give the numbers of the generic ones."""

from __future__ import annotations

import numpy as np
import pytest

from gbp_gtsam.factors import InterRobotFactor, SeenInterRobot
from gbp_gtsam.gaussian import schur_rows


def test_seen_rank1_potentials_match_linearize():
    rng = np.random.default_rng(3)
    B = 200
    xa = rng.normal(scale=2.0, size=(B, 4))
    seen = rng.normal(scale=2.0, size=(B, 4))
    seen[:5] = xa[:5]  # coincident positions: the velocity fallback
    xb = rng.normal(scale=2.0, size=(B, 4))  # the other robot's current mean
    stale = rng.random(B) < 0.5  # down links see `seen`, up links the current mean
    params = {"d_safe": np.full(B, 2.2), "stale": stale, "seen": seen}
    kind = SeenInterRobot(InterRobotFactor(sigma=0.01))
    xs = [xa, xb]
    skip, eta, row = kind.rank1_potentials(xs, params)
    lin = kind.linearize(xs, params)
    assert np.array_equal(skip, kind.skip(xs, params))
    assert skip.any() and not skip.all()
    assert np.array_equal(eta, lin.eta.T)
    assert np.array_equal(row, lin.row.T)
    seen_by = kind.other(xs, params)
    assert np.array_equal(seen_by[stale], seen[stale])
    assert np.array_equal(seen_by[~stale], xb[~stale])
    plain = InterRobotFactor(sigma=0.01).linearize((xa, seen_by), {"d_safe": params["d_safe"]})
    assert np.array_equal(plain.eta, lin.eta)


def test_pair_kernel_matches_two_calls():
    """Both slots stacked on the batch axis = one schur_rows call per slot."""
    rng = np.random.default_rng(4)
    B, d = 50, 4
    J = rng.normal(size=(B, 6, 2 * d))
    P = np.ascontiguousarray(np.moveaxis(J.transpose(0, 2, 1) @ J, 0, -1))
    q = rng.normal(size=(2 * d, B))
    iu, ju = np.triu_indices(d)
    C = []
    for _ in range(2):
        A = rng.normal(size=(B, d, d))
        C.append(np.ascontiguousarray(np.moveaxis(A @ A.transpose(0, 2, 1), 0, -1)[iu, ju]))
    c = [rng.normal(size=(d, B)) for _ in range(2)]
    l0, e0 = schur_rows(P, q, 0, d, d, d, C[1], c[1])
    l1, e1 = schur_rows(P, q, d, d, 0, d, C[0], c[0])
    perm = np.r_[d : 2 * d, 0:d]
    P2 = np.concatenate([P, P[perm][:, perm]], axis=2)
    q2 = np.concatenate([q, q[perm]], axis=1)
    l2, e2 = schur_rows(
        P2, q2, 0, d, d, d, np.concatenate([C[1], C[0]], 1), np.concatenate([c[1], c[0]], 1)
    )
    assert np.array_equal(l2, np.concatenate([l0, l1], 1))
    assert np.array_equal(e2, np.concatenate([e0, e1], 1))


@pytest.mark.parametrize("damping", [None, 0.4])
def test_fused_rank1_step_equals_generic_update(monkeypatch, damping):
    """The engine's fused rank-1 update gives the generic path's numbers (with radios
    failing, so stale incoming messages and views are exercised too; undamped and with
    the inter-robot messages damped)."""
    from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig, Simulator
    from gbp_gtsam.solvers.engine.updates import fused_rank1

    def crowd():
        sim = Simulator(
            PlannerConfig.gbpplanner_circle(
                horizon=4.0,
                internal_iterations=4,
                external_iterations=4,
                r_comms=12.0,
                comms_failure=0.3,
                inter_robot_damping=damping,
            )
        )
        for start, goal in (([-6, 0.0], [6, 0.2]), ([6, 0.3], [-6, 0.0]), ([0.2, -6], [0, 6])):
            sim.spawn(start, goal)
        return sim

    fused = crowd()
    calls = []
    orig = fused_rank1.step

    def counted(*a, **k):
        calls.append(1)
        return orig(*a, **k)

    monkeypatch.setattr(fused_rank1, "step", counted)
    for _ in range(10):
        fused.step()
    assert calls  # the fused path ran
    monkeypatch.setattr(fused_rank1, "applies", lambda eng, gs, r: False)
    generic = crowd()
    for _ in range(10):
        generic.step()
    assert fused.engine.groups[-1].active.any()
    for a, b in zip(fused.robots, generic.robots, strict=True):
        assert np.abs(a.mean - b.mean).max() < 1e-12
        assert np.abs(a.state - b.state).max() < 1e-12


def test_linear_pair_step_equals_generic_update(monkeypatch):
    """A whole linear binary group updating in one pass (dynamics chains with anchors,
    solved by solve_gbp) gives the generic update's numbers, and both paths run."""
    import gtsam

    from gbp_gtsam.factors import DynamicsFactor, PoseFactor
    from gbp_gtsam.solvers import GBPConfig, solve_gbp
    from gbp_gtsam.solvers.engine import GBPEngine
    from gbp_gtsam.solvers.engine.updates import pair

    rng = np.random.default_rng(5)
    dyn, pose = DynamicsFactor(sigma=0.3), PoseFactor(sigma=0.05)
    graph, initial = gtsam.NonlinearFactorGraph(), gtsam.Values()
    for chain in range(3):
        keys = [gtsam.symbol("x", 10 * chain + k) for k in range(6)]
        for key in keys:
            initial.insert(key, rng.normal(size=4))
        graph.add(pose.custom_factor([keys[0]], target=rng.normal(size=4)))
        graph.add(pose.custom_factor([keys[-1]], target=rng.normal(size=4)))
        for k in range(5):
            graph.add(dyn.custom_factor([keys[k], keys[k + 1]], dt=np.float64(0.5)))
    config = GBPConfig(max_iterations=8, tolerance=0.0)
    calls = []
    orig = GBPEngine._linear_pair_step
    monkeypatch.setattr(
        GBPEngine, "_linear_pair_step", lambda self, gs: (calls.append(1), orig(self, gs))
    )
    fast = solve_gbp(graph, initial, config)
    assert calls
    monkeypatch.setattr(pair, "applies", lambda gs, upd, refresh: False)
    slow = solve_gbp(graph, initial, config)
    for key in initial.keys():
        a, b = fast.values.atVector(key), slow.values.atVector(key)
        assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(b).max())
