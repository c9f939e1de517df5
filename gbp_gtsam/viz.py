"""Plots and animations of planner runs (matplotlib, Agg; GIF through Pillow)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402


def plot_trajectories(traj: np.ndarray, path: str | Path) -> None:
    """PNG of every robot's path; ``traj`` rows ``t, robot, x, y, vx, vy``."""
    fig, ax = plt.subplots(figsize=(6, 6))
    for rid in np.unique(traj[:, 1]):
        rows = traj[traj[:, 1] == rid]
        ax.plot(rows[:, 2], rows[:, 3], lw=0.8)
        ax.plot(rows[0, 2], rows[0, 3], "k.", ms=3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def animate(sim, path: str | Path, max_frames: int = 60, fps: int = 10) -> None:
    """GIF: robots as circles, their horizon variables as dots (frames subsampled)."""
    frames = sim.horizons
    idx = np.unique(np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).astype(int))
    allp = np.concatenate([f[2].reshape(-1, 2) for f in frames])
    lo, hi = allp.min(0) - 2, allp.max(0) + 2
    radius = sim.cfg.radius
    fig, ax = plt.subplots(figsize=(4, 4), dpi=60)

    def draw(i: int) -> None:
        ax.clear()
        t, _, hz = frames[idx[i]]
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_title(f"t = {t:.1f} s", fontsize=8)
        for h in hz:
            ax.add_patch(plt.Circle(h[0], radius, fill=False, lw=0.8))
            ax.plot(h[1:, 0], h[1:, 1], ".", ms=1.5)

    anim = FuncAnimation(fig, draw, frames=len(idx))
    anim.save(str(path), writer=PillowWriter(fps=fps))
    plt.close(fig)


def _draw_map(ax, world, resolution: float | None = None) -> None:
    """The map's obstacles (grey) under everything else."""
    xmin, xmax, ymin, ymax = world.bounds
    span = max(xmax - xmin, ymax - ymin)
    res = resolution or max(span / 600.0, 0.05)
    occ, extent = world.occupancy(res)
    if occ.any():
        ax.imshow(
            occ,
            extent=extent,
            origin="upper",
            cmap="Greys",
            vmin=0,
            vmax=1.6,
            interpolation="nearest",
            zorder=0,
        )
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")


def plot_run(world, rec, path: str | Path, title: str = "") -> None:
    """PNG of a run: map, every robot's global path (dashed) and trajectory (solid).

    ``rec`` is a :class:`~gbp_gtsam.scenarios.run.RunRecord`.
    """
    fig, ax = plt.subplots(figsize=(8, 8 * _aspect(world)))
    _draw_map(ax, world)
    n = rec.positions.shape[1]
    colours = plt.cm.tab20(np.arange(n) % 20)
    for j in range(n):
        gp = np.asarray(rec.paths[j])
        ax.plot(gp[:, 0], gp[:, 1], "--", color=colours[j], lw=0.6, alpha=0.6)
        p = rec.positions[:, j]
        p = p[~np.isnan(p[:, 0])]
        if len(p):
            ax.plot(p[:, 0], p[:, 1], "-", color=colours[j], lw=1.0)
            ax.plot(p[0, 0], p[0, 1], "o", color=colours[j], ms=3)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _aspect(world) -> float:
    xmin, xmax, ymin, ymax = world.bounds
    return float(np.clip((ymax - ymin) / max(xmax - xmin, 1e-9), 0.4, 1.5))


def animate_run(
    world, rec, path: str | Path, radius: float, max_frames: int = 80, fps: int = 10
) -> None:
    """GIF of a run: map, global paths, robots (circles) and their horizon variables."""
    frames = rec.horizons
    if not frames:
        return
    idx = np.unique(np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).astype(int))
    fig, ax = plt.subplots(figsize=(5.5, 5.5 * _aspect(world)), dpi=90)
    n = rec.positions.shape[1]
    colours = plt.cm.tab20(np.arange(max(n, 1)) % 20)

    def draw(i: int) -> None:
        ax.clear()
        _draw_map(ax, world)
        t, rids, hz = frames[idx[i]]
        for gp in rec.paths:
            gp = np.asarray(gp)
            ax.plot(gp[:, 0], gp[:, 1], "-", color="0.75", lw=0.5, zorder=1)
        for rid, h in zip(rids, hz, strict=True):
            c = colours[int(rid) % len(colours)]
            ax.add_patch(plt.Circle(h[0], radius, fill=False, lw=0.8, color=c, zorder=3))
            ax.plot(h[1:, 0], h[1:, 1], ".", ms=1.5, color=c, zorder=2)
        ax.set_title(f"t = {t:.1f} s, {len(rids)} robots", fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])

    anim = FuncAnimation(fig, draw, frames=len(idx))
    anim.save(str(path), writer=PillowWriter(fps=fps))
    plt.close(fig)
