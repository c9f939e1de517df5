"""Metrics over recorded runs: collisions, perpendicular path deviation, times, lengths, jerk.

A run is recorded as ``positions`` ``(T, N, 2)`` metres (NaN where robot ``i`` is absent at
sample ``t``: not spawned yet, or despawned), ``radii`` ``(N,)`` metres and sample ``times``
``(T,)`` seconds, increasing.

Perpendicular path deviation (PPD), over each robot's positions resampled every 100 ms:

* ``ppd_rmse``: the paper's eq. 6 read as the RMSE of the distance to the nearest *segment*
  of the planned polyline, ``sqrt(mean(d_seg²))`` (eq. 6 as printed squares an already
  squared distance);
* ``ppd_magics``: the formula behind the paper's numbers, magics' analysis script
  (``scripts/perpendicular-path-deviation.py``): per position the distance to the closest
  projection onto the infinite *lines* through the path's segments, ``d_line``, and per robot
  ``sqrt(mean(d_line))`` (a root of a mean distance, units √m); the script's lines are
  ``y = a x + b``, undefined for vertical segments, where we use the same projection in
  vector form; zero-length segments are skipped;
* ``ppd_sqrt_mean_segment``: ``sqrt(mean(d_seg))``, magics' formula on segments instead of
  lines (what this project reported as ``ppd_magics`` before 2026-12-15).

Smoothness, per robot, from its recorded positions (no resampling): the jerk ``j = d³p/dt³``
at every four consecutive present samples ``t_0 < t_1 < t_2 < t_3`` is estimated as six times
the third divided difference, ``j = 6·p[t_0, t_1, t_2, t_3]``, which at a uniform step ``dt``
is ``(p_3 − 3 p_2 + 3 p_1 − p_0) / dt³`` and is exact for a cubic; ``mean_squared_jerk`` is
the mean of ``|j|²`` over the robot's windows (m²/s⁶; NaN for fewer than four consecutive
samples). A constant-velocity line has zero jerk.

Across robots, ``*_mean`` and ``*_std`` are the mean and the **sample** standard deviation
(``ddof = 1``, as the script's ``statistics.stdev``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial import cKDTree

from gbp_gtsam.scenarios.world import point_segment_distance

if TYPE_CHECKING:
    from gbp_gtsam.scenarios.world import Map


def _check_run(positions: np.ndarray, radii: np.ndarray | None = None) -> np.ndarray:
    p = np.asarray(positions, float)
    if p.ndim != 3 or p.shape[2] != 2:
        raise ValueError(f"positions must have shape (T, N, 2), got {p.shape}")
    if radii is not None and np.shape(radii) != (p.shape[1],):
        raise ValueError(f"radii must have shape ({p.shape[1]},), got {np.shape(radii)}")
    return p


def inter_robot_collisions(
    positions: np.ndarray, radii: np.ndarray, times: np.ndarray | None = None
) -> tuple[int, list[tuple[float, int, int]]]:
    """Rising-edge collisions between robots' bounding circles.

    A pair ``(a, b)`` collides at sample ``t`` when ``|p_a − p_b| < r_a + r_b``; a collision is
    counted when the pair collides at ``t`` but not at ``t − 1`` (a pair in contact at the first
    sample counts once). Uses a KD-tree per sample, not all pairs.

    Args:
        positions: ``(T, N, 2)`` m, NaN where absent.
        radii: ``(N,)`` m.
        times: ``(T,)`` s for the events (default: sample indices).

    Returns:
        The number of collisions and the events ``(time, a, b)`` with ``a < b``.
    """
    p = _check_run(positions, radii)
    r = np.asarray(radii, float)
    t_axis = np.arange(len(p), dtype=float) if times is None else np.asarray(times, float)
    reach = 2 * float(r.max()) if len(r) else 0.0
    events: list[tuple[float, int, int]] = []
    previous: set[tuple[int, int]] = set()
    for t in range(len(p)):
        present = np.flatnonzero(~np.isnan(p[t]).any(axis=1))
        current: set[tuple[int, int]] = set()
        if len(present) > 1:
            pairs = cKDTree(p[t, present]).query_pairs(reach, output_type="ndarray")
            if len(pairs):
                a, b = present[pairs[:, 0]], present[pairs[:, 1]]
                dist = np.linalg.norm(p[t, a] - p[t, b], axis=1)
                hit = dist < r[a] + r[b]
                lo, hi = np.minimum(a, b)[hit], np.maximum(a, b)[hit]
                current = {(int(i), int(j)) for i, j in zip(lo, hi, strict=True)}
        events.extend((float(t_axis[t]), i, j) for i, j in sorted(current - previous))
        previous = current
    return len(events), events


def environment_collisions(
    positions: np.ndarray, radii: np.ndarray, world: Map, times: np.ndarray | None = None
) -> tuple[int, list[tuple[float, int]]]:
    """Rising-edge collisions of robots' bounding circles with the map's exact geometry.

    Robot ``i`` collides at ``t`` when :meth:`Map.collides_circle` says so; counted when it
    collides at ``t`` but not at ``t − 1``.

    Returns:
        The number of collisions and the events ``(time, robot)``.
    """
    p = _check_run(positions, radii)
    r = np.asarray(radii, float)
    t_axis = np.arange(len(p), dtype=float) if times is None else np.asarray(times, float)
    T, N = p.shape[:2]
    hit = np.zeros((T, N), bool)
    present = ~np.isnan(p).any(axis=2)
    tt, ii = np.nonzero(present)
    if len(tt):
        hit[tt, ii] = world.collides_circle(p[tt, ii], r[ii])
    rising = hit & ~np.vstack([np.zeros((1, N), bool), hit[:-1]])
    tt, ii = np.nonzero(rising)
    events = sorted((float(t_axis[t]), int(i)) for t, i in zip(tt, ii, strict=True))
    return len(events), events


def wall_crossings(
    positions: np.ndarray, world: Map, times: np.ndarray | None = None
) -> tuple[int, list[tuple[float, int]]]:
    """Timesteps in which a robot's centre moved through an obstacle (tunnelling).

    The straight segment from a robot's position at ``t − 1`` to ``t`` touching or crossing
    an obstacle (:meth:`Map.segment_distance` = 0) is one crossing at ``t``. A robot that
    plans around walls never has its centre in one: every crossing is a state jump no
    physical robot makes (e.g. a diverged plan).

    Returns:
        The number of crossings and the events ``(time, robot)``.
    """
    p = _check_run(positions)
    t_axis = np.arange(len(p), dtype=float) if times is None else np.asarray(times, float)
    both = ~np.isnan(p[1:]).any(axis=2) & ~np.isnan(p[:-1]).any(axis=2)
    tt, ii = np.nonzero(both)
    if not len(tt):
        return 0, []
    hit = world.segment_distance(p[tt, ii], p[tt + 1, ii]) <= 0.0
    events = sorted((float(t_axis[t + 1]), int(i)) for t, i in zip(tt[hit], ii[hit], strict=True))
    return len(events), events


def distance_to_path(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance (m) from points ``(n, 2)`` to the nearest segment of polyline ``path`` ``(m, 2)``.

    Returns ``(n,)``. A one-point path is a point.
    """
    pts = np.asarray(points, float).reshape(-1, 2)
    path = np.asarray(path, float).reshape(-1, 2)
    a, b = (path[:-1], path[1:]) if len(path) > 1 else (path, path)
    out = np.empty(len(pts))
    for i in range(0, len(pts), 4096):
        out[i : i + 4096] = point_segment_distance(pts[i : i + 4096], a, b).min(axis=1)
    return out


def distance_to_lines(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance (m) from points ``(n, 2)`` to the closest projection onto the infinite lines
    through the segments of ``path`` ``(m, 2)`` (magics' PPD): ``(n,)``.

    Zero-length segments are skipped; a path without a proper segment is a point.
    """
    pts = np.asarray(points, float).reshape(-1, 2)
    path = np.asarray(path, float).reshape(-1, 2)
    a, b = path[:-1], path[1:]
    keep = np.linalg.norm(b - a, axis=1) > 0
    a, b = a[keep], b[keep]
    if not len(a):
        return np.asarray(np.linalg.norm(pts - path[0], axis=1))
    u = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)
    out = np.empty(len(pts))
    for i in range(0, len(pts), 4096):
        p = pts[i : i + 4096, None, :] - a[None]  # (n, m, 2)
        # distance to the line = |component of p - a across u|
        out[i : i + 4096] = np.abs(p[..., 0] * u[None, :, 1] - p[..., 1] * u[None, :, 0]).min(1)
    return out


def resample(track: np.ndarray, times: np.ndarray, period: float) -> np.ndarray:
    """One robot's positions every ``period`` s by linear interpolation.

    Args:
        track: ``(T, 2)`` m, NaN where absent.
        times: ``(T,)`` s.
        period: resampling period (s).

    Returns:
        ``(k, 2)`` positions at ``t_first + j·period`` (``t_first`` = first present sample),
        interpolating only between consecutive present samples (gaps are skipped).
    """
    track = np.asarray(track, float)
    times = np.asarray(times, float)
    present = ~np.isnan(track).any(axis=1)
    idx = np.flatnonzero(present)
    if len(idx) == 0:
        return np.zeros((0, 2))
    grid = np.arange(times[idx[0]], times[idx[-1]] + 1e-9 * max(1.0, period), period)
    k = np.clip(np.searchsorted(times, grid, side="right") - 1, 0, len(times) - 1)
    k1 = np.minimum(k + 1, len(times) - 1)
    span = times[k1] - times[k]
    frac = np.where(span > 0, (grid - times[k]) / np.where(span > 0, span, 1.0), 0.0)
    exact = frac <= 1e-12
    ok = present[k] & (exact | present[k1])
    p1 = np.where(exact[:, None], track[k], track[k1])
    out = track[k] + frac[:, None] * (p1 - track[k])
    return np.asarray(out[ok])


def squared_jerk(track: np.ndarray, times: np.ndarray) -> np.ndarray:
    """``|j|²`` (m²/s⁶) of one robot at every window of four consecutive present samples.

    Args:
        track: ``(T, 2)`` m, NaN where absent.
        times: ``(T,)`` s, increasing.

    Returns:
        ``(w,)``: ``|6·p[t_0, t_1, t_2, t_3]|²`` per window (third divided difference; at a
        uniform step ``(p_3 − 3 p_2 + 3 p_1 − p_0) / dt³``); windows spanning an absence
        are skipped.
    """
    p = np.asarray(track, float)
    t = np.asarray(times, float)
    if len(p) < 4:
        return np.zeros(0)
    ok = ~np.isnan(p).any(axis=1)
    win = ok[:-3] & ok[1:-2] & ok[2:-1] & ok[3:]
    d1 = (p[1:] - p[:-1]) / (t[1:] - t[:-1])[:, None]  # p[t_i, t_i+1]
    d2 = (d1[1:] - d1[:-1]) / (t[2:] - t[:-2])[:, None]
    d3 = (d2[1:] - d2[:-1]) / (t[3:] - t[:-3])[:, None]
    j = 6.0 * d3[win]
    return np.asarray(j[:, 0] ** 2 + j[:, 1] ** 2)


def mean_squared_jerk(track: np.ndarray, times: np.ndarray) -> float:
    """Mean of :func:`squared_jerk` over one robot's windows (m²/s⁶); NaN for none."""
    sq = squared_jerk(track, times)
    return float(sq.mean()) if sq.size else math.nan


def ppd_rmse(d: np.ndarray) -> float:
    """``sqrt(mean(d²))`` (m): our reading of the paper's eq. 6. NaN for no samples."""
    d = np.asarray(d, float)
    return float(np.sqrt(np.mean(d**2))) if d.size else math.nan


def ppd_magics(d: np.ndarray) -> float:
    """``sqrt(mean(|d|))`` (units √m): magics' analysis formula, for ``d`` the distances to
    the closest line projection (:func:`distance_to_lines`). NaN for no samples."""
    d = np.asarray(d, float)
    return float(np.sqrt(np.mean(np.abs(d)))) if d.size else math.nan


#: The same root of a mean distance, for ``d`` the distances to the nearest segment.
ppd_sqrt_mean_segment = ppd_magics


def path_deviations(
    positions: np.ndarray,
    times: np.ndarray,
    paths: Sequence[np.ndarray | None],
    period: float = 0.1,
    lines: bool = False,
) -> list[np.ndarray]:
    """Per robot, the distances ``(k_i,)`` m of its positions resampled every ``period`` s to
    its planned polyline's nearest segment (``lines``: to the closest projection onto the
    segments' infinite lines, magics' PPD); empty for a robot without a path or samples."""
    p = _check_run(positions)
    if len(paths) != p.shape[1]:
        raise ValueError(f"need one path per robot ({p.shape[1]}), got {len(paths)}")
    dist = distance_to_lines if lines else distance_to_path
    out = []
    for i, path in enumerate(paths):
        if path is None:
            out.append(np.zeros(0))
            continue
        out.append(dist(resample(p[:, i], times, period), path))
    return out


@dataclass(frozen=True)
class RunMetrics:
    """The metrics of one run.

    Attributes:
        inter_robot_collisions: rising-edge robot–robot contacts, counted per pair.
        inter_robot_events: ``(time s, a, b)`` per contact.
        environment_collisions: rising-edge robot–obstacle contacts, counted per robot.
        environment_events: ``(time s, robot)`` per contact.
        wall_crossings: timesteps in which a robot's centre moved through an obstacle.
        wall_crossing_events: ``(time s, robot)`` per crossing.
        ppd_rmse: ``sqrt(mean(d_seg²))`` over all robots' resampled positions pooled (m).
        ppd_magics: ``sqrt(mean(d_line))`` over the same samples (√m), magics' formula.
        ppd_sqrt_mean_segment: ``sqrt(mean(d_seg))`` over the same samples (√m).
        ppd_rmse_per_robot, ppd_magics_per_robot, ppd_sqrt_mean_segment_per_robot: the same
            per robot (NaN: no path/samples).
        ppd_rmse_mean, ppd_rmse_std: mean and sample standard deviation over robots of the
            per-robot values (the paper's Table I columns use magics' formula:
            ``ppd_magics_mean``, ``ppd_magics_std``); likewise for the other two.
        makespan: with ``arrival_times``, the last arrival minus the first time any robot is
            present (s), NaN unless every robot arrived; without, the last time any robot is
            present minus the first.
        travel_times: per robot, with ``arrival_times`` its arrival time minus its first
            present time (s; NaN: never arrived); without, its time present.
        time_present: per robot, its last present time minus its first (s).
        arrived: per robot whether it arrived (``arrival_times`` given), else ``()``.
        path_lengths: per robot, length travelled over consecutive present samples (m).
        mean_squared_jerk_per_robot: per robot the mean of ``|d³p/dt³|²`` from the recorded
            positions (m²/s⁶, module docstring; NaN: fewer than four consecutive samples).
        mean_squared_jerk_mean, mean_squared_jerk_std: their mean and sample std (m²/s⁶).
        sample_period: resampling period used for PPD (s).
    """

    inter_robot_collisions: int
    inter_robot_events: tuple[tuple[float, int, int], ...]
    environment_collisions: int
    environment_events: tuple[tuple[float, int], ...]
    wall_crossings: int
    wall_crossing_events: tuple[tuple[float, int], ...]
    ppd_rmse: float
    ppd_magics: float
    ppd_sqrt_mean_segment: float
    ppd_rmse_per_robot: tuple[float, ...]
    ppd_magics_per_robot: tuple[float, ...]
    ppd_sqrt_mean_segment_per_robot: tuple[float, ...]
    ppd_rmse_mean: float
    ppd_rmse_std: float
    ppd_magics_mean: float
    ppd_magics_std: float
    ppd_sqrt_mean_segment_mean: float
    ppd_sqrt_mean_segment_std: float
    makespan: float
    travel_times: tuple[float, ...]
    path_lengths: tuple[float, ...]
    mean_squared_jerk_per_robot: tuple[float, ...]
    mean_squared_jerk_mean: float
    mean_squared_jerk_std: float
    sample_period: float
    time_present: tuple[float, ...] = ()
    arrived: tuple[bool, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly: lists instead of tuples, None instead of NaN."""

        def clean(v: Any) -> Any:
            if isinstance(v, float):
                return None if math.isnan(v) else v
            if isinstance(v, (tuple, list)):
                return [clean(x) for x in v]
            return v

        return {k: clean(v) for k, v in asdict(self).items()}


def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof 1; NaN for fewer than two values)."""
    v = np.array([x for x in values if not math.isnan(x)])
    if not len(v):
        return math.nan, math.nan
    return float(v.mean()), (float(v.std(ddof=1)) if len(v) > 1 else math.nan)


def _times_and_lengths(
    p: np.ndarray, times: np.ndarray, arrival_times: Sequence[float | None] | None
) -> tuple[list[float], tuple[float, ...], list[float], float, tuple[bool, ...]]:
    """Per robot its travel time (s; arrivals only when ``arrival_times`` is given), time
    present (s) and path length (m); the makespan (s) and who arrived (see
    :func:`compute_run_metrics`)."""
    N = p.shape[1]
    present = ~np.isnan(p).any(axis=2)
    travel, lengths = [], []
    for i in range(N):
        idx = np.flatnonzero(present[:, i])
        travel.append(float(times[idx[-1]] - times[idx[0]]) if len(idx) else math.nan)
        both = present[1:, i] & present[:-1, i]
        step = np.linalg.norm(np.diff(p[:, i], axis=0), axis=1)
        lengths.append(float(step[both].sum()))
    any_t = np.flatnonzero(present.any(axis=1))
    makespan = float(times[any_t[-1]] - times[any_t[0]]) if len(any_t) else math.nan
    present_s = tuple(travel)
    arrived: tuple[bool, ...] = ()
    if arrival_times is not None:
        if len(arrival_times) != N:
            raise ValueError(f"need one arrival time per robot ({N}), got {len(arrival_times)}")
        arr = np.array([math.nan if a is None else float(a) for a in arrival_times])
        arrived = tuple(bool(a) for a in np.isfinite(arr))
        first = np.array(
            [times[np.flatnonzero(present[:, i])[0]] if present[:, i].any() else math.nan
             for i in range(N)]
        )
        travel = [float(a - f) if ok else math.nan for a, f, ok in zip(arr, first, arrived,
                                                                         strict=True)]
        makespan = (
            float(arr.max() - times[any_t[0]]) if N and all(arrived) and len(any_t) else math.nan
        )
    return travel, present_s, lengths, makespan, arrived


def compute_run_metrics(
    positions: np.ndarray,
    radii: np.ndarray,
    times: np.ndarray,
    world: Map | None = None,
    paths: Sequence[np.ndarray | None] | None = None,
    sample_period: float = 0.1,
    arrival_times: Sequence[float | None] | None = None,
) -> RunMetrics:
    """All metrics of one run.

    Args:
        positions: ``(T, N, 2)`` m, NaN where absent.
        radii: ``(N,)`` m.
        times: ``(T,)`` s.
        world: map for environment collisions (None: not counted, 0).
        paths: per robot its planned ``(m, 2)`` polyline (None: no PPD).
        sample_period: PPD resampling period (s).
        arrival_times: per robot the time (s) it reached its goal, None or NaN if it never
            did; given, ``travel_times`` and ``makespan`` count arrivals only.
    """
    p = _check_run(positions, radii)
    times = np.asarray(times, float)
    if times.shape != (len(p),):
        raise ValueError(f"times must have shape ({len(p)},), got {times.shape}")
    n_ir, ev_ir = inter_robot_collisions(p, radii, times)
    n_env, ev_env = (0, []) if world is None else environment_collisions(p, radii, world, times)
    n_wall, ev_wall = (0, []) if world is None else wall_crossings(p, world, times)
    N = p.shape[1]
    none = [np.zeros(0)] * N
    devs = path_deviations(p, times, paths, sample_period) if paths is not None else none
    lines = (
        path_deviations(p, times, paths, sample_period, lines=True) if paths is not None else none
    )
    rmse_i = tuple(ppd_rmse(d) for d in devs)
    mag_i = tuple(ppd_magics(d) for d in lines)
    seg_i = tuple(ppd_sqrt_mean_segment(d) for d in devs)
    pooled = np.concatenate(devs) if devs else np.zeros(0)
    pooled_lines = np.concatenate(lines) if lines else np.zeros(0)
    travel, present_s, lengths, makespan, arrived = _times_and_lengths(p, times, arrival_times)
    rm, rs = _mean_std(rmse_i)
    mm, ms = _mean_std(mag_i)
    sm, ss = _mean_std(seg_i)
    jerk_i = tuple(mean_squared_jerk(p[:, i], times) for i in range(N))
    jm, js = _mean_std(jerk_i)
    return RunMetrics(
        inter_robot_collisions=n_ir,
        inter_robot_events=tuple(ev_ir),
        environment_collisions=n_env,
        environment_events=tuple(ev_env),
        wall_crossings=n_wall,
        wall_crossing_events=tuple(ev_wall),
        ppd_rmse=ppd_rmse(pooled),
        ppd_magics=ppd_magics(pooled_lines),
        ppd_sqrt_mean_segment=ppd_sqrt_mean_segment(pooled),
        ppd_rmse_per_robot=rmse_i,
        ppd_magics_per_robot=mag_i,
        ppd_sqrt_mean_segment_per_robot=seg_i,
        ppd_rmse_mean=rm,
        ppd_rmse_std=rs,
        ppd_magics_mean=mm,
        ppd_magics_std=ms,
        ppd_sqrt_mean_segment_mean=sm,
        ppd_sqrt_mean_segment_std=ss,
        makespan=makespan,
        travel_times=tuple(travel),
        path_lengths=tuple(lengths),
        mean_squared_jerk_per_robot=jerk_i,
        mean_squared_jerk_mean=jm,
        mean_squared_jerk_std=js,
        sample_period=sample_period,
        time_present=present_s,
        arrived=arrived,
    )
