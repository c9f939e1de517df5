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
