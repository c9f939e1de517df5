"""Template for a new factor: from its residual to a GBP-vs-LM check. Copy and edit.

The factor here: a robot (a ``Pose2``) measures its range to a known landmark,

    e = |t - L| - r          (1,)  m;  t the pose's translation, L the landmark, r the range

written as a residual only (step 1): the Jacobian comes from batched central
differences. Step 2 adds a hand-written Jacobian (optional, faster) and step 3 checks
it. Step 4 builds a graph that mixes the new factor with GTSAM's own (odometry
``BetweenFactorPose2`` and a prior, translated into batched kinds), step 5 solves it
with GBP and with LM and compares, step 6 draws the graph and the covariance ellipses.

    python examples/02_new_factor_template.py --out out/template
    python examples/02_new_factor_template.py --jacobian numeric
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import gtsam
import numpy as np

from gbp_gtsam import lie
from gbp_gtsam.factors import FactorKind
from gbp_gtsam.graph_viz import draw_graph, plot_covariance_ellipses, to_dot
from gbp_gtsam.solvers import GBPConfig, compare, solve_gbp, solve_lm
from gbp_gtsam.testing import assert_jacobians_match, assert_kernel_matches_custom_factor


# -- 1. the residual: batched, one array per slot ---------------------------------------
@dataclass(frozen=True)
class LandmarkRange(FactorKind):
    """Range from a Pose2 to a known landmark.

    Args:
        sigma: σ of the range (m).

    Per-instance params: ``landmark`` ``(2,)`` (m), ``r`` ``()`` the measured range (m).
    """

    sigma: float = 0.05

    name = "landmark-range"
    dims = (3,)  # tangent dimension of each slot
    spaces = ("Pose2",)  # "vector" or a Lie group: Pose2, Pose3, Rot2, Rot3
    residual_dim = 1
    param_shapes = {"landmark": (2,), "r": ()}

    def residual(self, xs, params):
        pose = xs[0]  # (B, 3): x, y, θ
        d = pose[:, :2] - params["landmark"]
        return (np.linalg.norm(d, axis=1) - params["r"])[:, None]  # (B, 1)

    def information(self, params, batch):
        return np.full((batch, 1, 1), self.sigma**-2)


# -- 2. (optional) the Jacobian by hand: w.r.t. δ in pose · Exp(δ) -------------------------
@dataclass(frozen=True)
class LandmarkRangeAnalytic(LandmarkRange):
    name = "landmark-range-analytic"

    def error(self, xs, params):
        pose = xs[0]
        d = pose[:, :2] - params["landmark"]
        n = np.linalg.norm(d, axis=1)
        u = d / np.maximum(n, 1e-12)[:, None]  # ∂|t - L|/∂t
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        J = np.zeros((pose.shape[0], 1, 3))  # t moves by R δt: ∂e/∂δt = uᵀ R; ∂e/∂δθ = 0
        J[:, 0, 0] = u[:, 0] * c + u[:, 1] * s
        J[:, 0, 1] = -u[:, 0] * s + u[:, 1] * c
        return (n - params["r"])[:, None], (J,)


# -- 3. checks on random points ----------------------------------------------------------
def check(kind: FactorKind, rng: np.random.Generator) -> None:
    """The hand-written Jacobian equals differences; the GBP kernel equals GTSAM's."""
    poses = lie.Pose2.expmap(rng.normal(size=(8, 3)) * 2.0)
    params = {"landmark": rng.normal(size=(8, 2)) * 5.0, "r": rng.uniform(1.0, 5.0, 8)}
    if not kind.numeric:
        assert_jacobians_match(kind, (poses,), params)
    assert_kernel_matches_custom_factor(kind, (poses,), params, rtol=1e-6, atol=1e-6)


# -- 4. a graph: odometry (GTSAM built-ins) + the new factor ----------------------------
def build(kind: FactorKind, n: int = 12, seed: int = 0):
    rng = np.random.default_rng(seed)
    graph, initial = gtsam.NonlinearFactorGraph(), gtsam.Values()
    odo_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.05, 0.05, 0.02]))
    graph.add(gtsam.PriorFactorPose2(0, gtsam.Pose2(0, 0, 0), odo_noise))
    landmarks = np.array([[3.0, 4.0], [-2.0, 5.0], [1.0, 9.0]])
    step = np.array([1.2, 0.0, 2 * np.pi / n])  # drive a circle
    truth = np.zeros((1, 3))
    for k in range(n):
        noisy = lie.Pose2.retract(truth, rng.normal(size=(1, 3)) * [0.3, 0.3, 0.1])
        initial.insert(k, lie.Pose2.to_gtsam(noisy[0]))
        if k + 1 < n:
            z = step + rng.normal(size=3) * [0.05, 0.05, 0.02]
            graph.add(gtsam.BetweenFactorPose2(k, k + 1, lie.Pose2.to_gtsam(z), odo_noise))
        for lm in landmarks:
            r = np.linalg.norm(truth[0, :2] - lm) + rng.normal() * kind.sigma
            graph.add(kind.custom_factor([k], landmark=lm, r=r))
        truth = lie.Pose2.compose(truth, step[None])
    return graph, initial


# -- 5. and 6. solve both ways, compare, draw ------------------------------------------------
def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description="new-factor template: residual to GBP vs LM")
    ap.add_argument("--out", type=Path, default=Path("out/template"))
    ap.add_argument("--jacobian", choices=["analytic", "numeric"], default="analytic")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    kind = LandmarkRangeAnalytic() if args.jacobian == "analytic" else LandmarkRange()
    check(kind, np.random.default_rng(1))
    graph, initial = build(kind)
    lm = solve_lm(graph, initial)
    gbp = solve_gbp(graph, initial, GBPConfig(max_iterations=500))
    cmp = compare(gbp, lm, graph)
    print(cmp.table(max_rows=4))
    print(f"max mean difference {cmp.max_mean_difference:.2e} after {gbp.iterations} iterations")
    (args.out / "graph.dot").write_text(to_dot(graph, lm.values))
    ax = draw_graph(graph, lm.values)
    ax.figure.savefig(args.out / "graph.png", dpi=110)
    plot_covariance_ellipses({"GBP": gbp, "LM": lm}, path=args.out / "ellipses.png", graph=graph)
    print(f"wrote {args.out / 'graph.dot'}, graph.png and ellipses.png")
    return {"gbp": gbp, "lm": lm, "comparison": cmp}


if __name__ == "__main__":
    main()
