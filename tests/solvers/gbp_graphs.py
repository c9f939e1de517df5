"""Graph builders shared by the GBP validation tests."""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from gbp_gtsam.factors import FactorKind

X = lambda i: gtsam.symbol("x", i)  # noqa: E731


@dataclass(frozen=True)
class BetweenKind(FactorKind):
    """Linear between factor on d-vectors: e = x1 - x0 - z."""

    d: int = 2
    sigma: float = 0.5
    name = "test-between"
    linear = True

    @property
    def dims(self):
        return (self.d, self.d)

    @property
    def residual_dim(self):
        return self.d

    param_shapes = {"z": (2,)}

    def error(self, xs, p):
        B = xs[0].shape[0]
        eye = np.broadcast_to(np.eye(self.d), (B, self.d, self.d))
        return xs[1] - xs[0] - p["z"], (-eye, eye)

    def information(self, p, B):
        return np.broadcast_to(np.eye(self.d) / self.sigma**2, (B, self.d, self.d))


@dataclass(frozen=True)
class RangeKind(FactorKind):
    """Range between two 2-D points: e = |x1 - x0| - r (nonlinear)."""

    sigma: float = 0.05
    name = "test-range"
    dims = (2, 2)
    residual_dim = 1
    param_shapes = {"r": ()}

    def error(self, xs, p):
        diff = xs[1] - xs[0]
        dist = np.linalg.norm(diff, axis=1)
        u = diff / dist[:, None]
        return (dist - p["r"])[:, None], (-u[:, None, :], u[:, None, :])

    def information(self, p, B):
        return np.full((B, 1, 1), 1.0 / self.sigma**2)


def vector_chain(n: int = 8, rng=None, tree: bool = False):
    """A linear chain (or tree) of 2-D vectors with a prior at the root."""
    rng = rng or np.random.default_rng(1)
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    g.add(gtsam.PriorFactorVector(X(0), np.zeros(2), gtsam.noiseModel.Isotropic.Sigma(2, 0.1)))
    for i in range(1, n):
        parent = (i - 1) // 2 if tree else i - 1
        z = rng.normal(size=2)
        nm = gtsam.noiseModel.Diagonal.Sigmas(rng.uniform(0.1, 0.5, size=2))
        g.add(gtsam.BetweenFactorVector(X(parent), X(i), z, nm))
    for i in range(n):
        v.insert(X(i), rng.normal(size=2))
    return g, v


def loopy_grid(rows: int, cols: int, d: int = 2, rng=None, kind: bool = True):
    """A grid of d-vectors with between factors to the right and below, weak priors."""
    rng = rng or np.random.default_rng(2)
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    between = BetweenKind(d=d, sigma=0.3)
    idx = lambda r, c: X(r * cols + c)  # noqa: E731
    for r in range(rows):
        for c in range(cols):
            v.insert(idx(r, c), rng.normal(size=d))
            g.add(
                gtsam.PriorFactorVector(
                    idx(r, c),
                    np.array([c, r, *[0.0] * (d - 2)][:d]),
                    gtsam.noiseModel.Isotropic.Sigma(d, 0.5),
                )
            )
    for r in range(rows):
        for c in range(cols):
            for rr, cc in ((r, c + 1), (r + 1, c)):
                if rr < rows and cc < cols:
                    z = np.array([cc - c, rr - r, *[0.0] * (d - 2)][:d]) + 0.1 * rng.normal(size=d)
                    if kind:
                        g.add(between.custom_factor([idx(r, c), idx(rr, cc)], z=z))
                    else:
                        g.add(
                            gtsam.BetweenFactorVector(
                                idx(r, c), idx(rr, cc), z, gtsam.noiseModel.Isotropic.Sigma(d, 0.3)
                            )
                        )
    return g, v


def range_graph(rng=None):
    """2-D points located by ranges to three anchors and to each other (nonlinear)."""
    rng = rng or np.random.default_rng(3)
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    anchors = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    truth = rng.uniform(2, 8, size=(5, 2))
    rk = RangeKind(sigma=0.05)
    for a, p in enumerate(anchors):
        g.add(
            gtsam.PriorFactorVector(
                gtsam.symbol("a", a), p, gtsam.noiseModel.Isotropic.Sigma(2, 1e-3)
            )
        )
        v.insert(gtsam.symbol("a", a), p + 0.01 * rng.normal(size=2))
    for i, t in enumerate(truth):
        v.insert(X(i), t + 0.5 * rng.normal(size=2))
        for a, p in enumerate(anchors):
            r = np.linalg.norm(t - p) + 0.02 * rng.normal()
            g.add(rk.custom_factor([gtsam.symbol("a", a), X(i)], r=r))
        if i:
            r = np.linalg.norm(t - truth[i - 1]) + 0.02 * rng.normal()
            g.add(rk.custom_factor([X(i - 1), X(i)], r=r))
    return g, v


def pose2_loop():
    """A Pose2 square loop with a loop closure (BetweenFactorPose2 / PriorFactorPose2)."""
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    g.add(
        gtsam.PriorFactorPose2(
            1, gtsam.Pose2(0, 0, 0), gtsam.noiseModel.Diagonal.Sigmas(np.array([0.3, 0.3, 0.1]))
        )
    )
    nm = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.2, 0.2, 0.1]))
    for a, b, z in [
        (1, 2, (2, 0, 0)),
        (2, 3, (2, 0, np.pi / 2)),
        (3, 4, (2, 0, np.pi / 2)),
        (4, 5, (2, 0, np.pi / 2)),
        (5, 2, (2, 0, np.pi / 2)),
    ]:
        g.add(gtsam.BetweenFactorPose2(a, b, gtsam.Pose2(*z), nm))
    for k, p in [
        (1, (0.5, 0, 0.2)),
        (2, (2.3, 0.1, -0.2)),
        (3, (4.1, 0.1, 1.57)),
        (4, (4, 2, 3.14)),
        (5, (2.1, 2.1, -1.57)),
    ]:
        v.insert(k, gtsam.Pose2(*p))
    return g, v


def gtsam_optimum(graph, initial):
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-14)
    params.setAbsoluteErrorTol(1e-14)
    params.setMaxIterations(200)
    return gtsam.LevenbergMarquardtOptimizer(graph, initial, params).optimize()


def max_gap(a: gtsam.Values, b: gtsam.Values) -> float:
    delta = a.localCoordinates(b)
    keys = a.keys()
    return max(float(np.abs(delta.at(k)).max()) for k in keys)
