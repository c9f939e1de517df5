"""A run's record: what it leaves behind as plain arrays (:class:`RunRecord`).

The record is built from the simulator's recorded trajectory and the spawn log
(:func:`record_of`); the metrics, the diagnosis, the results folder, the plots and the viewer
read it. In this package "record" means only this (the simulator's ``record()`` appends a
timestep to its trajectory; ``record_gap`` is a planner option).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gbp_gtsam.scenarios.runs.spawning import SpawnLog

Array = np.ndarray


@dataclass
class RunRecord:
    """What a run leaves behind (plain data, for metrics, plots and notebooks).

    Attributes:
        times: ``(T,)`` s.
        positions: ``(T, N, 2)`` m, NaN while robot ``n`` is absent.
        velocities: ``(T, N, 2)`` m/s, NaN while absent.
        radii: ``(N,)`` m.
        paths: per robot its global path ``(m, 2)`` (the straight line in local mode).
        starts, goals: ``(N, 2)`` m.
        spawn_times: ``(N,)`` s.
        horizons: per recorded timestep ``(t, robot ids, (n, K, 2) horizon means)``.
        gaps: per timestep the largest |GBP - LM| of the horizon positions (m), if recorded.
        gaps_velocity: the same of the horizon velocities (m/s).
        links: per ``horizons`` entry ``(t, LinkSnapshot)``: links and radios by robot id.
    """

    times: Array
    positions: Array
    velocities: Array
    radii: Array
    paths: list[Array]
    starts: Array
    goals: Array
    spawn_times: Array
    horizons: list[Any] = field(default_factory=list)
    gaps: list[float] = field(default_factory=list)
    gaps_velocity: list[float] = field(default_factory=list)
    links: list[Any] = field(default_factory=list)


def record_of(sim: Any, spawns: SpawnLog, radius: float) -> RunRecord:
    """The record of the run so far: ``sim``'s trajectory as ``(T, N, 2)`` arrays, one column
    per spawned robot of ``spawns`` in id order, every robot of radius ``radius`` m."""
    traj = np.asarray(sim.trajectory, dtype=float).reshape(-1, 6)
    times = np.unique(traj[:, 0]) if traj.size else np.zeros(0)
    ids = sorted(spawns.spawned)
    col = {rid: j for j, rid in enumerate(ids)}
    T, N = times.size, len(ids)
    pos = np.full((T, N, 2), np.nan)
    vel = np.full((T, N, 2), np.nan)
    if traj.size:
        ti = np.searchsorted(times, traj[:, 0])
        ci = np.array([col[int(r)] for r in traj[:, 1]])
        pos[ti, ci] = traj[:, 2:4]
        vel[ti, ci] = traj[:, 4:6]
    robots = [spawns.spawned[r] for r in ids]
    return RunRecord(
        times=times,
        positions=pos,
        velocities=vel,
        radii=np.full(N, radius),
        paths=[r.path for r in robots],
        starts=np.array([r.start for r in robots]).reshape(-1, 2),
        goals=np.array([r.goal for r in robots]).reshape(-1, 2),
        spawn_times=np.array([r.spawned_at for r in robots]),
        horizons=sim.horizons,
        gaps=list(sim.gaps),
        gaps_velocity=list(sim.gaps_velocity),
        links=sim.links,
    )
