"""A robot's planning horizon: timesteps, variables and its own (internal) factors.

Each robot plans over ``K`` states ``[x, y, vx, vy]`` (m, m/s) at times
``t0 * steps`` seconds from now, ``t0 = r / (2 v_target)``; variable 0 is the
current state, variable ``K-1`` the horizon state, both anchored by a pose factor.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, TypeAlias

import numpy as np
import numpy.typing as npt

# the horizon's timestep layout is the configuration's (re-exported: the old home)
from gbp_gtsam.scenarios.config.timesteps import LOOKAHEAD_MULTIPLE as LOOKAHEAD_MULTIPLE
from gbp_gtsam.scenarios.config.timesteps import horizon_steps as horizon_steps
from gbp_gtsam.scenarios.config.timesteps import horizon_timesteps as horizon_timesteps
from gbp_gtsam.scenarios.config.timesteps import time_unit as time_unit

#: Positions, states, means and times (m, m/s, s).
Array: TypeAlias = npt.NDArray[np.float64]
#: Segment and step indices.
IntArray: TypeAlias = npt.NDArray[np.int64]

@dataclass
class Robot:
    """State of one robot (mutable; the simulator owns it).

    Attributes:
        rid: unique id (never reused).
        radius: bounding-circle radius, m.
        goal: ``(2,)`` goal position, m.
        state: ``(4,)`` current state (anchor of variable 0).
        horizon: ``(4,)`` horizon state (anchor of variable K-1).
        mean: ``(K, 4)`` current estimate of the horizon variables.
        arrived: True once within the arrival threshold of the goal.
        path: ``(n, 2)`` global path (waypoints, m) or None (local mode: straight to goal).
        waypoint: index into ``path`` of the waypoint the horizon state heads for.
        segments: ``(K,)`` the tracking factors' current segment per horizon variable.
        spawned_at: simulation time (s) of the spawn.
        arrived_at: simulation time (s) it first came within the arrival tolerance of
            its goal, or None.
        iterations: internal GBP iterations run since it spawned.
    """

    rid: int
    radius: float
    goal: Array
    state: Array
    horizon: Array
    mean: Array
    arrived: bool = False
    history: list[Any] = field(default_factory=list)
    path: Array | None = None
    waypoint: int = 1
    segments: IntArray | None = None
    spawned_at: float = 0.0
    arrived_at: float | None = None
    iterations: int = 0


def initial_horizon(
    start: Array, goal: Array, v_target: float, T_horizon: float, start_velocity: bool = True
) -> tuple[Array, Array]:
    """Current and horizon states ``(4,), (4,)`` of a robot starting at ``start``.

    The horizon state lies toward the goal at ``min(v_target T_horizon, distance)`` with
    velocity ``v_target`` toward the goal (zero at the goal); the current state has the
    same velocity if ``start_velocity`` else zero.
    """
    start = np.asarray(start, dtype=float).reshape(2)
    goal = np.asarray(goal, dtype=float).reshape(2)
    d = goal - start
    dist = float(np.linalg.norm(d))
    u = d / dist if dist > 1e-12 else np.zeros(2)
    vel = u * v_target if dist > 1e-12 else np.zeros(2)
    current = np.concatenate([start, vel if start_velocity else np.zeros(2)])
    horizon = np.concatenate([start + u * min(v_target * T_horizon, dist), vel])
    return current, horizon


def interpolate(current: Array, horizon: Array, steps: IntArray) -> Array:
    """Means ``(K, 4)`` linearly interpolated from ``current`` to ``horizon`` by step."""
    w = (steps / float(steps[-1]))[:, None]
    return (1.0 - w) * np.asarray(current)[None] + w * np.asarray(horizon)[None]


def step_dts(t0: float, steps: IntArray) -> Array:
    """``(K-1,)`` seconds between consecutive variables, ``t0 · gap``."""
    return t0 * np.diff(steps).astype(np.float64)


def arc_points(path: Array, s: Array) -> tuple[Array, IntArray]:
    """Points at arc lengths ``s`` ``(m,)`` along polyline ``path`` ``(n, 2)``.

    Returns the points ``(m, 2)`` and the index ``(m,)`` of the segment each lies on
    (clipped to the path's ends).
    """
    path = np.asarray(path, dtype=float)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.clip(np.asarray(s, dtype=float), 0.0, cum[-1])
    idx = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    frac = (s - cum[idx]) / np.where(seg[idx] > 0, seg[idx], 1.0)
    pts = path[idx] + frac[:, None] * (path[idx + 1] - path[idx])
    return pts, idx


def initial_on_path(
    path: Array, v_target: float, T_horizon: float, steps: IntArray, start_velocity: bool = True
) -> tuple[Array, Array, Array, int, IntArray]:
    """Current state, horizon state, means ``(K, 4)``, waypoint, segments along a path.

    Variable ``k`` starts at arc length ``min(v T, L) · steps_k / steps_{K-1}`` along the
    path, moving at ``v_target`` along its segment; the horizon state heads for the first
    waypoint beyond it. Also returns the segment of every variable ``(K,)``. Without
    ``start_velocity`` the current state is at rest and the velocities ramp linearly up to
    the horizon's.
    """
    path = np.asarray(path, dtype=float)
    L = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    s = min(v_target * T_horizon, L) * steps / steps[-1]
    pts, seg = arc_points(path, s)
    d = path[seg + 1] - path[seg]
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    means = np.concatenate([pts, u * v_target], axis=1)
    if s[-1] >= L - 1e-9:
        means[-1, 2:] = 0.0
    if not start_velocity:
        means[:, 2:] *= (steps / steps[-1])[:, None]
        means[-1, 2:] = 0.0 if s[-1] >= L - 1e-9 else u[-1] * v_target
    waypoint = int(min(seg[-1] + 1, len(path) - 1))
    return means[0].copy(), means[-1].copy(), means, waypoint, seg


def check_path(path: Sequence[Sequence[float]] | Array, start: Array, goal: Array) -> Array:
    """A validated ``(n, 2)`` global path from ``start`` to ``goal`` (``path``: points
    ``(n, 2)``, any array-like)."""
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 2 or path.shape[0] < 2:
        raise ValueError(f"a global path must be (n >= 2, 2), got shape {path.shape}")
    if not np.all(np.isfinite(path)):
        raise ValueError("a global path must be finite")
    if np.linalg.norm(path[0] - start) > 1e-6 or np.linalg.norm(path[-1] - goal) > 1e-6:
        raise ValueError(
            f"a global path must run from the start {start.tolist()} to the goal "
            f"{goal.tolist()}, got {path[0].tolist()} ... {path[-1].tolist()}"
        )
    keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-9])
    return path[keep] if keep.sum() >= 2 else np.stack([start, goal])
