"""The circle scenario: N robots on a circle swap to their antipodal points."""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from gbp_gtsam.scenarios.simulator import PlannerConfig, Simulator

Array = np.ndarray


def circle_radius(n: int, robot_radius: float) -> float:
    """``max(25, n r / 2)`` m: 25 m up to 50 robots of 1 m, ~π r of arc between robots."""
    return max(25.0, n * robot_radius / 2.0)


def circle_simulator(
    n: int, config: PlannerConfig, radius: float | None = None, field=None
) -> Simulator:
    """A :class:`Simulator` with ``n`` robots evenly on a circle, goals antipodal."""
    if n < 1:
        raise ValueError(f"need at least one robot, got {n}")
    R = circle_radius(n, config.radius) if radius is None else radius
    sim = Simulator(config, field)
    th = 2 * np.pi * np.arange(n) / n
    for t in th:
        p = R * np.array([np.cos(t), np.sin(t)])
        sim.spawn(p, -p)
    return sim


def count_collisions(traj: Array, radii: dict[int, float]) -> int:
    """Rising-edge inter-robot collisions per pair (private helper until ``metrics.py``).

    Args:
        traj: ``(n, 6)`` rows ``t, robot, x, y, vx, vy``, grouped by time.
        radii: robot id -> radius (m).
    Returns:
        number of (pair, time) where bounding circles intersect at t_n but not t_{n-1}.
    """
    rmax = max(radii.values()) if radii else 0.0
    prev: set[tuple[int, int]] = set()
    count = 0
    for t in np.unique(traj[:, 0]):
        rows = traj[traj[:, 0] == t]
        ids = rows[:, 1].astype(int)
        now = set()
        if len(rows) > 1:
            for i, j in cKDTree(rows[:, 2:4]).query_pairs(2 * rmax):
                d = np.linalg.norm(rows[i, 2:4] - rows[j, 2:4])
                if d < radii[ids[i]] + radii[ids[j]]:
                    now.add((min(ids[i], ids[j]), max(ids[i], ids[j])))
        count += len(now - prev)
        prev = now
    return count


def _progress_bar(enabled: bool):
    if not enabled or not sys.stderr.isatty():
        return None

    def show(i: int, n: int) -> None:
        w = 30
        f = int(w * i / n)
        sys.stderr.write(f"\r[{'#' * f}{'.' * (w - f)}] {i}/{n}")
        if i == n:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def run_circle(
    n: int, out: str | Path, config: PlannerConfig, steps: int = 1000,
    progress: bool = True, gif: bool = True,
) -> dict:
    """Run the circle with ``n`` robots for at most ``steps``; write results into ``out``.

    Writes ``metrics.json``, ``trajectories.csv``, ``trajectories.png``, ``run.gif``.
    """
    import gtsam

    import gbp_gtsam
    from gbp_gtsam import viz

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sim = circle_simulator(n, config)
    radii = {r.rid: r.radius for r in sim.robots}
    sim.run(steps, progress=_progress_bar(progress))
    traj = np.array(sim.trajectory)
    arrived = all(r.arrived for r in sim.robots + sim.finished)
    metrics = {
        "scenario": "circle",
        "robots": n,
        "seed": config.seed,
        "config": asdict(config),
        "versions": {
            "gbp_gtsam": gbp_gtsam.__version__,
            "gtsam": getattr(gtsam, "__version__", "unknown"),
            "numpy": np.__version__,
        },
        "steps": sim.step_index,
        "all_arrived": arrived,
        "makespan_s": float(sim.time) if arrived else None,
        "interrobot_collisions": count_collisions(traj, radii),
        "gap_max": max(sim.gaps) if sim.gaps else None,
        "gaps": sim.gaps or None,
    }
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    np.savetxt(
        out / "trajectories.csv", traj, delimiter=",", header="t,robot,x,y,vx,vy",
        comments="", fmt=["%.4f", "%d", "%.6f", "%.6f", "%.6f", "%.6f"],
    )
    viz.plot_trajectories(traj, out / "trajectories.png")
    if gif:
        viz.animate(sim, out / "run.gif")
    return metrics
