"""When a robot's horizon variables sit: the timestep layout of the planning horizon.

A robot plans ``K`` states at times ``t0 * steps`` seconds from now, ``t0 = r / (2 v_target)``
(the time to cover its radius at half its target speed) and ``steps`` the integer gaps
``[0, 1, 2, 3, 5, 7, 9, 12, ...]`` up to the horizon. The configuration checks the layout
(:func:`~gbp_gtsam.scenarios.config.params.check_combinations`) and the planner builds its
variables on it.
"""

from __future__ import annotations

import math

import numpy as np

Array = np.ndarray

#: Each gap of the horizon steps is repeated this many times (1,1,1,2,2,2,...).
LOOKAHEAD_MULTIPLE = 3


def horizon_steps(H: int, multiple: int = LOOKAHEAD_MULTIPLE) -> Array:
    """Integer steps ``[0, 1, 2, 3, 5, 7, 9, 12, ...]`` up to ``H`` (last clipped to H).

    Args:
        H: horizon in units of ``t0`` (>= 1).
        multiple: how often each gap repeats.

    Returns:
        ``(K,)`` int64 array, strictly increasing, starting at 0, ending at ``H``.
    """
    if H < 1:
        raise ValueError(f"horizon H must be >= 1 step of t0, got {H}")
    steps = [0]
    gap, count = 1, 0
    while steps[-1] < H:
        steps.append(min(steps[-1] + gap, H))
        count += 1
        if count == multiple:
            gap, count = gap + 1, 0
    return np.asarray(steps, dtype=np.int64)


def time_unit(radius: float, v_target: float) -> float:
    """``t0 = r / (2 v_target)`` seconds."""
    if radius <= 0 or v_target <= 0:
        raise ValueError(f"radius and v_target must be positive, got {radius}, {v_target}")
    return radius / (2.0 * v_target)


def horizon_timesteps(radius: float, v_target: float, T_horizon: float) -> tuple[float, Array]:
    """``(t0, steps)`` for a robot of ``radius`` m at ``v_target`` m/s over ``T_horizon`` s."""
    t0 = time_unit(radius, v_target)
    H = int(math.floor(T_horizon / t0 + 1e-9))
    return t0, horizon_steps(H)


__all__ = ["LOOKAHEAD_MULTIPLE", "horizon_steps", "horizon_timesteps", "time_unit"]
