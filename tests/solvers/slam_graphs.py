"""Small versions of GTSAM's benchmark graphs for the SLAM tests (seeded, built here)."""

from __future__ import annotations

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, V, X


def pose2_walk(
    n: int = 24, closures: int = 10, seed: int = 0
) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """A scaled-down w100: a random walk on a unit grid (odometry between consecutive
    poses), loop closures between poses at the same place, a prior (σ = 1e-3) on pose 0;
    initial values: the odometry composed (drifting)."""
    rng = np.random.default_rng(seed)
    truth = [gtsam.Pose2()]
    for _ in range(n - 1):
        turn = rng.choice([-np.pi / 2, 0.0, 0.0, np.pi / 2])
        truth.append(truth[-1].compose(gtsam.Pose2(1.0, 0.0, turn)))
    odo = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.05, 0.05, 0.02]))
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(gtsam.PriorFactorPose2(0, truth[0], gtsam.noiseModel.Isotropic.Sigma(3, 1e-3)))
    pose = truth[0]
    values.insert(0, pose)
    for i in range(n - 1):
        z = truth[i].between(truth[i + 1])
        noisy = z.compose(gtsam.Pose2(*(rng.normal(size=3) * [0.05, 0.05, 0.02])))
        graph.add(gtsam.BetweenFactorPose2(i, i + 1, noisy, odo))
        pose = pose.compose(noisy)
        values.insert(i + 1, pose)
    pairs = [
        (i, j)
        for i in range(n)
        for j in range(i + 3, n)
        if np.linalg.norm(truth[i].translation() - truth[j].translation()) < 1.5
    ]
    for k in rng.permutation(len(pairs))[:closures]:
        i, j = pairs[k]
        z = truth[i].between(truth[j]).compose(gtsam.Pose2(*(rng.normal(size=3) * 0.02)))
        graph.add(gtsam.BetweenFactorPose2(i, j, z, odo))
    return graph, values


def pose3_loop(n: int = 8, seed: int = 1) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """Poses on a circle (a turn about z and a climb per step), odometry and one loop
    closure back to pose 0, a prior on pose 0; initial values perturbed."""
    rng = np.random.default_rng(seed)
    step = gtsam.Pose3(gtsam.Rot3.Rz(2 * np.pi / n), np.array([1.0, 0.0, 0.1]))
    truth = [gtsam.Pose3()]
    for _ in range(n - 1):
        truth.append(truth[-1].compose(step))
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.02] * 3 + [0.05] * 3))
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(gtsam.PriorFactorPose3(0, truth[0], gtsam.noiseModel.Isotropic.Sigma(6, 1e-3)))
    for i in range(n):
        j = (i + 1) % n
        z = truth[i].between(truth[j]).retract(rng.normal(size=6) * 0.02)
        graph.add(gtsam.BetweenFactorPose3(i, j, z, noise))
        values.insert(i, truth[i].retract(rng.normal(size=6) * 0.2))
    return graph, values


def imu(
    seconds: int = 4, seed: int = 0, bias_prior: bool = False
) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """A short GTSAM ImuFactorExample: one ImuFactor per second (pose, velocity and a shared
    bias with no prior), priors on the first and last-but-one states, noisy initial
    states; ``bias_prior``: also a prior (σ = 0.1) on the bias."""
    dt = 1e-2
    scenario = gtsam.ConstantTwistScenario(
        np.array([np.radians(30), -np.radians(30), 0.0]), np.array([2.0, 0.0, 0.0])
    )
    bias = gtsam.imuBias.ConstantBias(np.array([-0.3, 0.1, 0.2]), np.array([0.1, 0.3, -0.1]))
    params = gtsam.PreintegrationParams.MakeSharedU(9.81)
    params.setGyroscopeCovariance(1e-6 * np.eye(3))
    params.setAccelerometerCovariance(1e-6 * np.eye(3))
    params.setIntegrationCovariance(1e-14 * np.eye(3))
    runner = gtsam.ScenarioRunner(scenario, params, dt, bias)
    rng = np.random.default_rng(seed)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()

    def prior(i: int, t: float) -> None:
        s = scenario.navState(t)
        graph.add(gtsam.PriorFactorPose3(X(i), s.pose(), gtsam.noiseModel.Isotropic.Sigma(6, 0.1)))
        graph.add(
            gtsam.PriorFactorVector(V(i), s.velocity(), gtsam.noiseModel.Isotropic.Sigma(3, 0.1))
        )

    values.insert(B(0), bias)
    values.insert(X(0), scenario.navState(0.0).pose())
    values.insert(V(0), scenario.navState(0.0).velocity())
    prior(0, 0.0)
    pim = gtsam.PreintegratedImuMeasurements(params, bias)
    i = 0
    for k, t in enumerate(np.arange(0.0, seconds, dt)):
        pim.integrateMeasurement(
            runner.measuredSpecificForce(t), runner.measuredAngularVelocity(t), dt
        )
        if (k + 1) % 100 == 0:
            graph.add(gtsam.ImuFactor(X(i), V(i), X(i + 1), V(i + 1), B(0), pim))
            pim.resetIntegration()
            s = scenario.navState(t + dt)
            noise = gtsam.Pose3(gtsam.Rot3.Expmap(0.1 * rng.normal(size=3)), rng.normal(size=3))
            values.insert(X(i + 1), s.pose().compose(noise))
            values.insert(V(i + 1), s.velocity() + 0.1 * rng.normal(size=3))
            i += 1
    prior(seconds - 1, float(seconds - 1))
    if bias_prior:
        graph.add(
            gtsam.PriorFactorConstantBias(B(0), bias, gtsam.noiseModel.Isotropic.Sigma(6, 0.1))
        )
    return graph, values


def max_gap(a: gtsam.Values, b: gtsam.Values) -> float:
    """Largest tangent-space component of ``a``'s difference from ``b``."""
    return float(np.abs(b.localCoordinates(a).vector()).max())


def spherical_sfm(seed: int = 42) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """GTSAM's SFMExample_SphericalCamera: Unit3 bearings (σ = 0.01) of 8 points from 8
    spherical cameras on a circle, priors (σ = 0.1) on camera 0 and point 0; noise-free
    measurements (f* ≈ 0); initial values the truth perturbed by 0.1 (seeded). The graph
    ``benchmarks/bench_slam.py`` measures (its ``load_spherical``, imported from there)."""
    import sys
    from pathlib import Path

    bench = str(Path(__file__).resolve().parents[2] / "benchmarks")
    if bench not in sys.path:  # (bench_slam imports its sibling bench_gtsam_graphs)
        sys.path.insert(0, bench)
    import bench_slam

    graph, values = bench_slam.load_spherical(seed)
    return graph, values
