"""How robots move between timesteps: each along its plan, its horizon state toward its
waypoint, and whether it has arrived (all robots at once, rows of ``(N, .)`` arrays).

The step after the solve in the planner's timestep (scenario → robots → links → engine →
means → **motion** → record).
"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
import numpy.typing as npt

#: A float array (states ``(N, 4)``, plans ``(N, K, 4)``, times ``(K,)``).
Array: TypeAlias = npt.NDArray[np.float64]
#: Which robots (``(N,)`` booleans).
BoolArray: TypeAlias = npt.NDArray[np.bool_]


def plan_increment(means: Array, times: Array, dt: float, motion: str) -> Array:
    """How far each robot moves in one timestep: its plan ``means`` ``(N, K, 4)``
    interpolated at ``dt`` s ahead, minus the plan's start, ``(N, 4)``; ``times`` ``(K,)``
    s are the horizon variables' times.

    Within the first gap (``dt <= t_1``) this is the references' update
    ``(dt / t_1)·(μ_1 − μ_0)``; a longer timestep follows the plan through the later
    variables instead of extrapolating the first step (which is unstable: ``dt / t0``
    times the first increment). ``motion`` "first_step" always extrapolates the first step.
    """
    if motion == "first_step":
        return (dt / float(times[1])) * (means[:, 1] - means[:, 0])
    K = times.size
    k = int(np.clip(np.searchsorted(times, dt, side="right") - 1, 0, K - 2))
    t0, t1 = float(times[k]), float(times[k + 1])
    w = (dt - t0) / (t1 - t0)
    return (1.0 - w) * means[:, k] + w * means[:, k + 1] - means[:, 0]


def advance_horizons(
    horizon: Array,
    target: Array,
    state: Array,
    *,
    v_target: float,
    dt: float,
    horizon_speed: str,
    leash: float,
    horizon_s: float,
) -> Array:
    """The horizon states ``(N, 4)`` after one timestep.

    Each robot's horizon position ``horizon`` ``(N, 2)`` m moves toward its ``target``
    ``(N, 2)`` (waypoint or goal) at ``min(v_target, d / dt)`` (``horizon_speed``
    "arrive") or ``min(v_target, d)`` (the references' first-order approach within
    ``v_target`` metres); its velocity is that motion's. With ``leash > 0`` a horizon more
    than ``leash · v_target · horizon_s`` m ahead of the robot (``state`` ``(N, 4)``,
    already moved) waits.
    """
    d = target - horizon
    dist = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
    if horizon_speed == "arrive":
        speed = np.minimum(v_target, dist / dt)
    else:
        speed = np.minimum(v_target, dist)
    far = dist > 1e-12
    u = np.where(far[:, None], d / np.where(far, dist, 1.0)[:, None], 0.0)
    step = u * speed[:, None] * dt
    if leash > 0:
        lead = horizon - state[:, :2]
        held = lead[:, 0] ** 2 + lead[:, 1] ** 2 > (leash * v_target * horizon_s) ** 2
        step[held] = 0.0
    return np.concatenate([horizon + step, u * speed[:, None]], 1)


def at_goal(state: Array, goal: Array, tol: float | Array) -> BoolArray:
    """Which robots ``(N,)`` are within ``tol`` m (a scalar or per robot) of their
    ``goal`` ``(N, 2)``, from ``state`` ``(N, 4)``."""
    g = goal - state[:, :2]
    near: BoolArray = np.sqrt(g[:, 0] * g[:, 0] + g[:, 1] * g[:, 1]) < tol
    return near
