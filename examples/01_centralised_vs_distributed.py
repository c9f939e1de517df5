"""Centralised (LM) vs distributed (GBP) on one robot's planning horizon.

The graph (one robot, K horizon variables ``[x, y, vx, vy]``)::

    pose ── x0 ── dyn ── x1 ── dyn ── x2 ── … ── x(K-1) ── pose
                         │            │
                      obstacle     obstacle          (a disc obstacle on the way)

Both solvers get the same ``gtsam.NonlinearFactorGraph`` (every factor is a
``gtsam.CustomFactor`` made from a factor kind); GBP runs batched message passing,
LM the centralised reference. The script prints the comparison table and saves a
plot of the factor-graph error per GBP iteration with the LM optimum as a line.

    python examples/01_centralised_vs_distributed.py --out out/example
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gtsam
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gbp_gtsam.factors import DistanceField, DynamicsFactor, ObstacleFactor, PoseFactor  # noqa: E402
from gbp_gtsam.solvers import GBPConfig, compare, solve_gbp, solve_lm  # noqa: E402


def build(K: int = 12, dt: float = 0.4):
    """A horizon from (-8, 0.3) to (8, 0) past a disc obstacle of radius 2 m at the origin."""
    xs = np.linspace(-10.0, 10.0, 201)
    X, Y = np.meshgrid(xs, xs[::-1])
    field = DistanceField.from_occupancy(X**2 + Y**2 < 2.0**2, (-10.0, 10.0, -10.0, 10.0))
    pose = PoseFactor(sigma=1e-15)
    dyn = DynamicsFactor(sigma=0.5)
    obs = ObstacleFactor(field, d_o=2.0, sigma=0.05)
    start, goal = np.array([-8.0, 0.3, 4.0, 0.0]), np.array([8.0, 0.0, 4.0, 0.0])
    key = lambda k: gtsam.symbol("x", k)  # noqa: E731
    graph, initial = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(pose.custom_factor([key(0)], target=start))
    graph.add(pose.custom_factor([key(K - 1)], target=goal))
    for k in range(K):
        # start both solvers from a path bent over the top of the obstacle: the problem
        # is non-convex, and a straight start through the disc is a poor local optimum
        bump = np.array([0.0, 3.0 * np.sin(np.pi * k / (K - 1)), 0.0, 0.0])
        initial.insert(key(k), start + (goal - start) * k / (K - 1) + bump)
        if k + 1 < K:
            graph.add(dyn.custom_factor([key(k), key(k + 1)], dt=dt))
        if 0 < k < K - 1:
            graph.add(obs.custom_factor([key(k)]))
    return graph, initial


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description="LM vs GBP on one robot's horizon")
    ap.add_argument("--out", type=Path, default=Path("out/example"))
    ap.add_argument("--iterations", type=int, default=300)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    graph, initial = build()
    lm = solve_lm(graph, initial)
    gbp = solve_gbp(graph, initial, GBPConfig(max_iterations=args.iterations, damping=0.3))
    cmp = compare(gbp, lm, graph)
    print(cmp)
    (args.out / "comparison.json").write_text(json.dumps(cmp.to_dict(), indent=2))
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.semilogy([h.iteration for h in gbp.history], [h.error for h in gbp.history], label="GBP")
    ax.axhline(graph.error(lm.values), color="k", ls="--", label="LM optimum")
    ax.set_xlabel("GBP iteration")
    ax.set_ylabel("factor-graph error")
    ax.set_title("distributed GBP vs centralised LM")
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out / "error_vs_iteration.png", dpi=120)
    print(f"wrote {args.out / 'error_vs_iteration.png'} and {args.out / 'comparison.json'}")


if __name__ == "__main__":
    main()
