"""Draw one figure per planning factor into docs/figures/ (PNG, Agg backend).

Run from the repository root:  PYTHONPATH=. python docs/figures/make_factor_figures.py
"""

from __future__ import annotations

from pathlib import Path

import gtsam
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gbp_gtsam.factors import (  # noqa: E402
    DistanceField,
    DynamicsFactor,
    InterRobotFactor,
    ObstacleFactor,
    PoseFactor,
    TrackingFactor,
)

OUT = Path(__file__).resolve().parent
DPI = 90


def tracking_figure() -> None:
    path = np.array([[-8.0, 0.0], [0.0, 0.0], [0.0, 8.0]])
    g = np.linspace(-4.0, 3.0, 18)
    X, Y = np.meshgrid(g, g)
    pos = np.stack([X.ravel(), Y.ravel()], axis=1)
    fig, axes = plt.subplots(1, 3, figsize=(14, 5.0))
    panels = [
        (0, "printed", "segment 0 (before the switch)"),
        (1, "printed", "segment 1, eq. 3 as printed"),
        (1, "toward_corner", "segment 1, corner='toward_corner'"),
    ]
    for ax, (seg, corner, title) in zip(axes, panels, strict=True):
        kind = TrackingFactor([path], corner=corner)
        d = (path[seg + 1] - path[seg]) / np.linalg.norm(path[seg + 1] - path[seg])
        x = np.concatenate([pos, np.tile(2.0 * d, (len(pos), 1))], axis=1)  # |v| = 2 m/s
        params = {"path": np.zeros(len(pos), int), "segment": np.full(len(pos), seg)}
        m = kind.measure((x,), params)
        lin = kind.linearize((x,), params)
        # direction of the factor's Gauss-Newton step (paper Jacobian): toward x_meas
        J = kind.error((x,), params)[1][0][:, 0, :2]
        norm = np.linalg.norm(J, axis=1)
        u = -J / np.where(norm > 0, norm, 1.0)[:, None] * 0.28
        q = m["q"]
        ax.scatter(pos[q, 0], pos[q, 1], s=70, c="#b8e6b8", marker="s", lw=0, label="q true")
        qv = ax.quiver(
            pos[:, 0],
            pos[:, 1],
            u[:, 0],
            u[:, 1],
            m["h"],
            cmap="viridis",
            angles="xy",
            scale_units="xy",
            scale=1.0,
            width=0.005,
            clim=(0, 1),
        )
        ax.plot(path[:, 0], path[:, 1], color="0.4", lw=3, label="global path")
        ax.plot(*path[seg : seg + 2].T, color="tab:orange", lw=1.5, label="current segment")
        circ = plt.Circle(path[1], kind.r_switch, fill=False, ls="--", color="tab:red")
        ax.add_patch(circ)
        ax.set(xlim=(-4.3, 3.3), ylim=(-4.3, 3.3), aspect="equal", title=title)
        ax.set_xlabel("x [m]")
        assert np.all(np.isfinite(lin.eta))
    axes[0].set_ylabel("y [m]")
    axes[0].legend(loc="lower right", fontsize=8)
    fig.colorbar(qv, ax=axes, shrink=0.8, label="h (eq. 4)")
    fig.suptitle(
        "Tracking factor: direction of its pull (Gauss-Newton step, paper Jacobian), colour h;"
        " velocity 2 m/s along the segment; dashed circle: r_switch"
    )
    fig.savefig(OUT / "tracking_factor.png", dpi=DPI, bbox_inches="tight")
    plt.close(fig)


def _small_map() -> DistanceField:
    n, res = 120, 0.1
    c = (np.arange(n) + 0.5) * res - 6.0
    X, Y = np.meshgrid(c, -c)
    occ = (np.hypot(X - 2.0, Y - 1.5) < 1.2) | ((np.abs(X + 2.0) < 0.6) & (np.abs(Y + 1.0) < 2.5))
    return DistanceField.from_occupancy(occ, (-6.0, 6.0, -6.0, 6.0), blur=0.5)


def obstacle_figure() -> None:
    field = _small_map()
    g = np.linspace(-6.5, 6.5, 261)
    X, Y = np.meshgrid(g, g)
    p = np.stack([X.ravel(), Y.ravel()], axis=1)
    x = np.concatenate([p, np.zeros_like(p)], axis=1)
    sdf = field.distance(p).reshape(X.shape)
    h_sdf = ObstacleFactor(field, d_o=1.5).error((x,), {})[0].reshape(X.shape)
    h_gbp = ObstacleFactor(field, mode="gbpplanner").error((x,), {})[0].reshape(X.shape)
    ext = (g[0], g[-1], g[0], g[-1])
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.3))
    im = axes[0].imshow(sdf, origin="lower", extent=ext, cmap="RdBu", vmin=-2, vmax=4)
    axes[0].contour(X, Y, sdf, levels=[0.0], colors="k", linewidths=1)
    fig.colorbar(im, ax=axes[0], label="signed distance [m]")
    axes[0].set_title("DistanceField.distance\n(outside = obstacle)")
    im = axes[1].imshow(h_sdf, origin="lower", extent=ext, cmap="magma", vmin=0, vmax=2)
    axes[1].contour(X, Y, sdf, levels=[0.0, 1.5], colors=["w", "c"], linewidths=1)
    fig.colorbar(im, ax=axes[1], label="h")
    axes[1].set_title("mode='sdf': h = max(0, 1 - sdf/d_o)\nd_o = 1.5 m (cyan), sdf = 0 (white)")
    im = axes[2].imshow(h_gbp, origin="lower", extent=ext, cmap="magma", vmin=0, vmax=1)
    fig.colorbar(im, ax=axes[2], label="h")
    axes[2].set_title("mode='gbpplanner':\nh = 1 - image (blur 0.5 m)")
    for ax in axes:
        ax.set(xlabel="x [m]", aspect="equal")
        ax.plot([-6, 6, 6, -6, -6], [-6, -6, 6, 6, -6], color="0.5", lw=0.8, ls=":")
    axes[0].set_ylabel("y [m]")
    fig.tight_layout()
    fig.savefig(OUT / "obstacle_factor.png", dpi=DPI)
    plt.close(fig)


def inter_robot_figure() -> None:
    kind = InterRobotFactor()
    dist = np.linspace(0.0, 6.0, 601)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for r in (1.0, 2.0):
        d_safe = float(InterRobotFactor.safety_distance(r))
        xa = np.zeros((len(dist), 4))
        xb = np.zeros((len(dist), 4))
        xb[:, 0] = dist
        params = {"d_safe": np.full(len(dist), d_safe)}
        e, (ja, _) = kind.error((xa, xb), params)
        active = ~kind.skip((xa, xb), params)
        axes[0].plot(dist, e[:, 0], label=f"r = {r:g} m, d_safe = {d_safe:g} m")
        jx = np.where(active, ja[:, 0, 0], np.nan)
        line = axes[1].plot(dist[1:], jx[1:], label=f"d_safe = {d_safe:g} m")[0]
        axes[1].plot(0.0, jx[0], "o", color=line.get_color(), mfc="none")
    axes[1].annotate(
        "coincident: fallback direction\n(rel. velocity, else +x)",
        (0.0, -1 / 2.2),
        xytext=(0.6, -0.3),
        fontsize=8,
        arrowprops={"arrowstyle": "->"},
    )
    axes[0].set(xlabel="|p_a - p_b| [m]", ylabel="h", title="h = 1 - |p_a - p_b| / d_safe")
    axes[1].set(
        xlabel="|p_a - p_b| [m] (b on +x of a)",
        ylabel="dh/dx_a [1/m]",
        title="Jacobian (skipped beyond d_safe)",
    )
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "inter_robot_factor.png", dpi=DPI)
    plt.close(fig)


def dynamics_figure() -> None:
    kind = DynamicsFactor(sigma=0.1)
    dt = 0.5
    lam = kind.information({"dt": np.array([dt])}, 1)[0]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.0))
    vmax = np.abs(lam).max()
    axes[0].imshow(lam, cmap="RdBu_r", vmin=-vmax, vmax=vmax)
    for i in range(4):
        for j in range(4):
            colour = "w" if abs(lam[i, j]) > 0.5 * vmax else "k"
            axes[0].text(j, i, f"{lam[i, j]:.0f}", ha="center", va="center", color=colour)
    labels = ["x", "y", "vx", "vy"]
    axes[0].set(xticks=range(4), yticks=range(4), xticklabels=labels, yticklabels=labels)
    axes[0].set_title(f"Λ for Δt = {dt} s, σ_d = 0.1 (rows = residual rows)")
    dts = np.logspace(-1.5, 0.5, 50)
    lams = kind.information({"dt": dts}, len(dts))
    for (i, j), lab in zip(
        [(0, 0), (0, 2), (2, 2)], ["12/Δt³", "-6/Δt² (abs)", "4/Δt"], strict=True
    ):
        axes[1].loglog(dts, np.abs(lams[:, i, j]) * 0.1**2, label=lab)
    axes[1].set(xlabel="Δt [s]", ylabel="entry × σ_d²", title="white-noise-acceleration blocks")
    axes[1].grid(alpha=0.3, which="both")
    axes[1].legend()
    fig.tight_layout()
    fig.savefig(OUT / "dynamics_factor.png", dpi=DPI)
    plt.close(fig)


def pose_figure() -> None:
    """An anchored chain (pose + dynamics factors) solved by LM."""
    n, dt = 9, 0.5
    start = np.array([0.0, 0.0, 2.0, 0.0])
    goal = np.array([4.0, 3.0, 0.0, 2.0])
    pose, dyn = PoseFactor(), DynamicsFactor()
    keys = [gtsam.symbol("x", i) for i in range(n)]
    graph = gtsam.NonlinearFactorGraph()
    graph.add(pose.custom_factor([keys[0]], target=start))
    graph.add(pose.custom_factor([keys[-1]], target=goal))
    for i in range(n - 1):
        graph.add(dyn.custom_factor([keys[i], keys[i + 1]], dt=dt))
    init = gtsam.Values()
    for i, k in enumerate(keys):
        init.insert(k, start + (goal - start) * i / (n - 1))
    res = gtsam.LevenbergMarquardtOptimizer(
        graph, init, gtsam.LevenbergMarquardtParams()
    ).optimize()
    xs = np.array([res.atVector(k) for k in keys])
    x0 = np.array([init.atVector(k) for k in keys])
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    ax.plot(x0[:, 0], x0[:, 1], "o--", color="0.6", label="initial (interpolated)")
    ax.plot(xs[:, 0], xs[:, 1], "o-", color="tab:blue", label="LM solution")
    ax.quiver(
        xs[:, 0],
        xs[:, 1],
        xs[:, 2],
        xs[:, 3],
        color="tab:blue",
        angles="xy",
        scale_units="xy",
        scale=4.0,
        width=0.004,
    )
    ax.plot(*xs[[0, -1], :2].T, "s", ms=12, mfc="none", mec="tab:red", label="pose factors σ=1e-15")
    ax.set(
        xlabel="x [m]",
        ylabel="y [m]",
        aspect="equal",
        title="Anchored horizon: pose + dynamics factors",
    )
    ax.legend(fontsize=8, loc="upper left")
    ax.margins(0.12)
    fig.tight_layout()
    fig.savefig(OUT / "pose_factor.png", dpi=DPI)
    plt.close(fig)


def main() -> None:
    tracking_figure()
    obstacle_figure()
    inter_robot_figure()
    dynamics_figure()
    pose_figure()


if __name__ == "__main__":
    main()
