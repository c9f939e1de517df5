"""A synthetic large run (e.g. 1,200 robots × 7,000 timesteps) for the viewer's benchmark.

Positions follow smooth closed curves at about ``speed`` m/s with centimetre jitter (what
GBP trajectories look like to a compressor); every robot is present at every timestep (the
worst case for file size: a real junction run despawns robots on arrival). Horizons and
links are computed only for the timesteps the viewer stores: :attr:`LazyFrames.times`
tells :func:`~gbp_gtsam.viewer.data.build_view_data` the entry times without building them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from gbp_gtsam.scenarios.simulation.recording import link_snapshot

Array = np.ndarray


class LazyFrames(Sequence):
    """A sequence of per-timestep entries built on access by ``make(i)``."""

    def __init__(self, times: Array, make: Callable[[int], Any]) -> None:
        self.times = np.asarray(times, float)
        self._make = make

    def __len__(self) -> int:
        return len(self.times)

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return [self._make(k) for k in range(*i.indices(len(self)))]
        return self._make(int(i))


def synthetic_record(
    robots: int = 1200,
    steps: int = 7000,
    *,
    dt: float = 0.1,
    K: int = 17,
    horizon_s: float = 8.0,
    side: float = 600.0,
    speed: float = 5.0,
    r_comms: float = 20.0,
    gamma: float = 0.1,
    radius: float = 1.0,
    seed: int = 0,
):
    """A :class:`~gbp_gtsam.scenarios.runs.runner.RunRecord` of ``robots`` over ``steps`` timesteps.

    Robot ``j`` moves on ``c_j + A_j (sin(w_j t + a_j), sin(u_j t + b_j))`` inside a square
    of ``side`` m, plus 5 mm (and 5 mm/s) Gaussian jitter; its horizon means are the curve
    ``K`` times ``horizon_s / (K - 1)`` s apart from now on; links join robots within
    ``r_comms``, and a radio is off with probability ``gamma`` per timestep.
    """
    from gbp_gtsam.scenarios.runs import RunRecord

    rng = np.random.default_rng(seed)
    N, T = int(robots), int(steps) + 1
    times = np.round(np.arange(T) * dt, 9)
    amp = rng.uniform(0.15, 0.35, (N, 2)) * side
    centre = rng.uniform(-0.5, 0.5, (N, 2)) * (side - 2 * amp)
    # angular rates so that the speed is about `speed` m/s
    rate = speed / np.hypot(amp[:, 0], amp[:, 1])[:, None] * rng.uniform(0.8, 1.2, (N, 2))
    phase = rng.uniform(0, 2 * np.pi, (N, 2))

    def curve(t: Array) -> Array:
        """``(len(t), N, 2)`` positions on the curves at times ``t``."""
        t = np.asarray(t, float)[:, None, None]
        return centre + amp * np.sin(rate * t + phase)

    pos = np.empty((T, N, 2))
    vel = np.empty((T, N, 2))
    for a in range(0, T, 500):
        t = times[a : a + 500, None, None]
        pos[a : a + 500] = centre + amp * np.sin(rate * t + phase)
        vel[a : a + 500] = amp * rate * np.cos(rate * t + phase)
    pos += rng.normal(0.0, 0.005, pos.shape)
    vel += rng.normal(0.0, 0.005, vel.shape)
    offsets = np.linspace(0.0, horizon_s, K)
    ids = np.arange(N)

    def horizon(i: int):
        h = curve(times[i] + offsets)  # (K, N, 2)
        return (times[i], ids, h.transpose(1, 0, 2))

    def links(i: int):
        radio = np.random.default_rng([seed, i]).random(N) >= gamma
        pairs = cKDTree(pos[i]).query_pairs(r_comms, output_type="ndarray")
        a = np.concatenate([pairs[:, 0], pairs[:, 1]])
        b = np.concatenate([pairs[:, 1], pairs[:, 0]])
        return (times[i], link_snapshot(ids, a, b, radio[a] & radio[b], radio))

    paths = [pos[:: max(1, T // 40), j].copy() for j in range(N)]
    return RunRecord(
        times=times,
        positions=pos,
        velocities=vel,
        radii=np.full(N, radius),
        paths=paths,
        starts=pos[0].copy(),
        goals=pos[-1].copy(),
        spawn_times=np.zeros(N),
        horizons=LazyFrames(times, horizon),
        links=LazyFrames(times, links),
    )


def synthetic_metrics(rec: Any, flagged: Sequence[int] = ()) -> dict[str, Any]:
    """A ``metrics.json``-like dict for a synthetic record: robot status with some flags."""
    N = rec.positions.shape[1]
    bad = set(int(j) for j in flagged)
    return {
        "scenario": "synthetic",
        "mode": "pt",
        "planner": "sp",
        "solver": "gbp",
        "robots": N,
        "steps": len(rec.times) - 1,
        "robot_status": [
            {
                "robot": j,
                "arrived": j not in bad,
                "arrival_time": None if j in bad else float(rec.times[-1]),
                "max_speed": 5.0,
                "flags": ["stuck"] if j in bad else [],
            }
            for j in range(N)
        ],
    }
