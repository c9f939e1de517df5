"""Which of a timestep's iterations run the internal and the external factors.

A schedule of ``T_I`` internal and ``T_E`` external passes over ``n = max(T_I, T_E)``
iterations is a pair of ``(n,)`` bool arrays ``(internal, external)``; iteration ``i``
runs the internal factors if ``internal[i]`` and the inter-robot ones if
``external[i]`` (internal first when both). Pure functions, no state.
"""

from __future__ import annotations

import numpy as np

Array = np.ndarray


def _spread(count: int, n: int) -> Array:
    """``count`` of ``n`` slots spread evenly (first slot always used when count>0)."""
    out = np.zeros(n, dtype=bool)
    if count:
        out[np.floor(np.arange(count) * n / count).astype(int)] = True
    return out


def _first(count: int, n: int) -> Array:
    out = np.zeros(n, dtype=bool)
    out[:count] = True
    return out


def _last(count: int, n: int) -> Array:
    out = np.zeros(n, dtype=bool)
    out[n - count :] = True
    return out


def _centred(count: int, n: int) -> Array:
    out = np.zeros(n, dtype=bool)
    lo = (n - count) // 2
    out[lo : lo + count] = True
    return out


def _half_half(count: int, n: int) -> Array:
    out = np.zeros(n, dtype=bool)
    head = (count + 1) // 2
    tail = count - head
    out[:head] = True
    if tail:
        out[n - tail :] = True
    return out


_SCHEDULES = {
    "interleave-evenly": _spread,
    "soon-as-possible": _first,
    "late-as-possible": _last,
    "centred": _centred,
    "half-beginning-half-end": _half_half,
}

#: Valid schedule names.
SCHEDULES: tuple[str, ...] = tuple(_SCHEDULES)


def schedule(name: str, T_I: int, T_E: int) -> tuple[Array, Array]:
    """``(internal, external)`` ``(n,)`` bool masks, ``n = max(T_I, T_E)``.

    Raises:
        ValueError: unknown ``name`` (listing the valid ones) or negative counts.
    """
    if name not in _SCHEDULES:
        raise ValueError(f"unknown schedule {name!r}; valid schedules: {', '.join(SCHEDULES)}")
    if T_I < 0 or T_E < 0:
        raise ValueError(f"iteration counts must be >= 0, got T_I={T_I}, T_E={T_E}")
    n = max(T_I, T_E)
    fn = _SCHEDULES[name]
    return fn(T_I, n), fn(T_E, n)
