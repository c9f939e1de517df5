"""Kinds on Lie-group variables in the engine: translated built-ins, a user's own kind."""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
import pytest
from gbp_graphs import gtsam_optimum, loopy_grid, max_gap, pose2_loop

from gbp_gtsam import lie
from gbp_gtsam.factors import FactorKind
from gbp_gtsam.solvers import EngineOptions, GBPConfig, GBPEngine, analyse, solve_gbp, solve_lm
from gbp_gtsam.testing import assert_jacobians_match, assert_kernel_matches_custom_factor


def pose3_graph(n: int = 6, seed: int = 0):
    """A Pose3 ring with a loop closure, plus a Rot3 and a Point3 pair."""
    rng = np.random.default_rng(seed)
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    n6 = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.05, 0.05, 0.05, 0.1, 0.1, 0.1]))
    g.add(gtsam.PriorFactorPose3(0, gtsam.Pose3(), n6))
    step = gtsam.Pose3(gtsam.Rot3.Ypr(0.9, 0.1, -0.2), gtsam.Point3(1.0, 0.1, 0.0))
    pose = gtsam.Pose3()
    for k in range(n):
        v.insert(k, pose.retract(0.15 * rng.normal(size=6)))
        g.add(gtsam.BetweenFactorPose3(k, (k + 1) % n, step, n6))
        pose = pose.compose(step)
    n3 = gtsam.noiseModel.Isotropic.Sigma(3, 0.1)
    g.add(gtsam.PriorFactorRot3(100, gtsam.Rot3.Rx(3.0), n3))
    g.add(gtsam.BetweenFactorRot3(100, 101, gtsam.Rot3.Ry(3.1), n3))
    g.add(gtsam.RangeFactor3D(1, 200, 2.0, gtsam.noiseModel.Isotropic.Sigma(1, 0.05)))
    g.add(gtsam.PriorFactorPoint3(200, gtsam.Point3(1.0, 1.5, 0.5), n3))
    v.insert(100, gtsam.Rot3.Rx(2.9))
    v.insert(101, gtsam.Rot3.Rx(2.9).compose(gtsam.Rot3.Ry(3.0)))
    v.insert(200, gtsam.Point3(1.2, 1.4, 0.4))
    return g, v


@pytest.mark.parametrize("build", [pose2_loop, pose3_graph], ids=["pose2", "pose3"])
def test_translated_path_equals_per_factor_path_iteration_by_iteration(build):
    """The batched kinds linearise in the engine's chart exactly as GTSAM's
    ``linearize`` at the re-centred origins: the same means after every iteration."""
    g, v = build()
    engines = []
    for translate in (True, False):
        variables, groups = analyse(g, v, translate=translate)
        engines.append(GBPEngine(variables, groups, EngineOptions()))
    assert any(x.g.kind is not None for x in engines[0].groups)
    assert all(x.g.kind is None for x in engines[1].groups)
    for _ in range(25):
        for e in engines:
            e.iterate()
        assert max_gap(engines[0].values(), engines[1].values()) < 1e-9


def test_pose3_graph_fixed_point_is_the_lm_optimum():
    g, v = pose3_graph()
    res = solve_gbp(g, v, GBPConfig(max_iterations=500))
    ref = solve_lm(g, v)
    assert res.converged
    assert max_gap(ref.values, res.values) < 1e-7


@dataclass(frozen=True)
class MyPose2Between(FactorKind):
    """A user's Pose2 between factor: ``e = Log(z⁻¹ x1⁻¹ x2)``, isotropic σ."""

    sigma: float = 0.1
    name = "my-pose2-between"
    dims = (3, 3)
    spaces = ("Pose2", "Pose2")
    residual_dim = 3
    param_shapes = {"z": (3,)}

    def residual(self, xs, params):
        return lie.Pose2.local(params["z"], lie.Pose2.between(xs[0], xs[1]))

    def information(self, params, batch):
        return np.broadcast_to(np.eye(3) / self.sigma**2, (batch, 3, 3))


@dataclass(frozen=True)
class MyPose2BetweenAnalytic(MyPose2Between):
    name = "my-pose2-between-analytic"

    def error(self, xs, params):
        h = lie.Pose2.between(xs[0], xs[1])
        e = lie.Pose2.local(params["z"], h)
        J2 = lie.Pose2.dlog(e)
        return e, (-J2 @ lie.Pose2.adjoint(lie.Pose2.inverse(h)), J2)


def _ring(kind, n: int = 7, seed: int = 1):
    rng = np.random.default_rng(seed)
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    g.add(gtsam.PriorFactorPose2(0, gtsam.Pose2(), gtsam.noiseModel.Isotropic.Sigma(3, 0.05)))
    z = np.array([1.0, 0.2, 2 * np.pi / n])
    pose = np.zeros((1, 3))
    for k in range(n):
        v.insert(k, lie.Pose2.to_gtsam(lie.Pose2.retract(pose, 0.2 * rng.normal(size=(1, 3)))[0]))
        g.add(kind.custom_factor([k, (k + 1) % n], z=z + 0.05 * rng.normal(size=3)))
        pose = lie.Pose2.compose(pose, z[None])
    return g, v


@pytest.mark.parametrize(
    "kind", [MyPose2Between(), MyPose2BetweenAnalytic()], ids=["numeric", "analytic"]
)
def test_users_pose2_kind_gets_the_batched_path_and_the_lm_optimum(kind):
    g, v = _ring(kind)
    variables, groups = analyse(g, v)
    assert any(x.kind == kind for x in groups)  # batched, not per-factor
    res = solve_gbp(g, v, GBPConfig(max_iterations=500))
    ref = solve_lm(g, v)
    gt = gtsam_optimum(g, v)  # GTSAM's LM on the kind's CustomFactors
    assert res.converged
    assert max_gap(ref.values, res.values) < 1e-7
    assert max_gap(gt, ref.values) < 1e-7


def test_users_pose2_kinds_check_out_with_the_testing_helpers():
    rng = np.random.default_rng(4)
    xs = tuple(lie.Pose2.expmap(rng.normal(size=(5, 3))) for _ in range(2))
    params = {"z": lie.Pose2.expmap(rng.normal(size=(5, 3)))}
    assert_jacobians_match(MyPose2BetweenAnalytic(), xs, params)
    assert_kernel_matches_custom_factor(MyPose2BetweenAnalytic(), xs, params)
    assert_kernel_matches_custom_factor(MyPose2Between(), xs, params, rtol=1e-6, atol=1e-6)
    with pytest.raises(ValueError, match="already numerical"):
        assert_jacobians_match(MyPose2Between(), xs, params)


def test_kind_on_the_wrong_group_names_key_and_types():
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    g.add(MyPose2Between().custom_factor([1, 2], z=np.zeros(3)))
    v.insert(1, gtsam.Pose2())
    v.insert(2, gtsam.Pose3())
    with pytest.raises(ValueError, match="on 2, which is not a Pose2: it holds a Pose3"):
        analyse(g, v)


def _sparse_masks(engine, rng, p):
    return {gi: rng.random(gs.g.size) < p for gi, gs in enumerate(engine.groups)}


@pytest.mark.parametrize("build", [pose2_loop, pose3_graph, lambda: loopy_grid(6, 6)])
def test_sparse_updates_keep_beliefs_equal_to_a_full_resum(build):
    """Sparse iterations shift only moved columns and add message changes into the group
    sums in place: the beliefs equal those summed from scratch from the messages."""
    g, v = build()
    variables, groups = analyse(g, v)
    engine = GBPEngine(variables, groups)
    rng = np.random.default_rng(0)
    for t in range(40):
        engine.iterate(update=None if t % 7 == 0 else _sparse_masks(engine, rng, 0.1))
        kept = [cl.bel.copy() for cl in engine.classes]
        engine.refresh_beliefs(means=False)
        for cl, bel in zip(engine.classes, kept, strict=True):
            np.testing.assert_allclose(cl.bel, bel, rtol=1e-9, atol=1e-9 * np.abs(bel).max())
