"""Run metrics: rising-edge collisions, path deviation, times and lengths."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from gbp_gtsam.scenarios.runs.metrics import (
    RunMetrics,
    compute_run_metrics,
    distance_to_lines,
    distance_to_path,
    environment_collisions,
    inter_robot_collisions,
    mean_squared_jerk,
    path_deviations,
    ppd_magics,
    ppd_rmse,
    resample,
    squared_jerk,
)
from gbp_gtsam.scenarios.world import Map


def _head_on(T: int = 201, back_and_forth: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Two robots swapping along the x axis, passing through each other."""
    times = np.linspace(0.0, 20.0, T)
    x = np.linspace(-10.0, 10.0, T)
    if back_and_forth:
        x = 10.0 * np.sin(2 * np.pi * times / 20.0)
    pos = np.zeros((T, 2, 2))
    pos[:, 0, 0], pos[:, 1, 0] = x, -x
    return pos, times


def test_passing_through_counts_one_collision_per_contact():
    pos, times = _head_on()
    n, events = inter_robot_collisions(pos, np.array([1.0, 1.0]), times)
    assert n == 1
    t, a, b = events[0]
    assert (a, b) == (0, 1)
    gap = np.abs(pos[:, 0, 0] - pos[:, 1, 0])
    assert t == times[np.flatnonzero(gap < 2.0)[0]]  # the first sample in contact


def test_every_new_contact_counts_again():
    pos, times = _head_on(401, back_and_forth=True)  # they meet at t = 0, 10 and 20
    n, events = inter_robot_collisions(pos, np.array([1.0, 1.0]), times)
    assert n == 3
    assert [e[0] for e in events][1] == pytest.approx(10.0, abs=1.0)


def test_absent_robots_do_not_collide_and_spawning_into_contact_counts():
    pos, times = _head_on()
    pos[:120, 1] = np.nan  # robot 1 appears after they have met
    assert inter_robot_collisions(pos, np.array([1.0, 1.0]), times)[0] == 0
    pos2 = np.zeros((5, 2, 2))
    pos2[:2, 1] = np.nan  # robot 1 spawns on top of robot 0 at sample 2
    n, events = inter_robot_collisions(pos2, np.array([1.0, 1.0]))
    assert n == 1 and events[0] == (2.0, 0, 1)


def test_kdtree_count_matches_all_pairs_brute_force():
    rng = np.random.default_rng(4)
    T, N = 60, 40
    pos = np.cumsum(rng.normal(scale=0.6, size=(T, N, 2)), axis=0) + rng.uniform(-8, 8, (1, N, 2))
    pos[rng.random((T, N)) < 0.05] = np.nan
    radii = rng.uniform(0.3, 1.2, N)
    n, events = inter_robot_collisions(pos, radii)
    brute = 0
    prev: set[tuple[int, int]] = set()
    for t in range(T):
        cur = set()
        for a, b in itertools.combinations(range(N), 2):
            if np.isnan(pos[t, [a, b]]).any():
                continue
            if np.linalg.norm(pos[t, a] - pos[t, b]) < radii[a] + radii[b]:
                cur.add((a, b))
        brute += len(cur - prev)
        prev = cur
    assert n == brute > 0
    assert len(events) == n


def test_environment_collisions_rising_edge_per_robot():
    world = Map.open((-20, 20, -20, 20), boxes=[(4, 6, -10, 10)])
    T = 101
    pos = np.zeros((T, 2, 2))
    pos[:, 0, 0] = np.linspace(0, 10, T)  # crosses the wall once
    pos[:, 1] = [-10.0, 0.0]  # never near it
    pos[60:, 1] = [5.0, 0.0]  # ... until it is teleported into it
    n, events = environment_collisions(pos, np.array([0.5, 0.5]), world)
    assert n == 2
    first_touch = np.flatnonzero(pos[:, 0, 0] > 4 - 0.5)[0]
    assert events == sorted([(float(first_touch), 0), (60.0, 1)])


def test_ppd_zero_on_the_path_and_offset_c():
    path = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    s = np.linspace(0, 20, 201)
    on = np.where(s[:, None] <= 10, np.c_[s, 0 * s], np.c_[10 + 0 * s, s - 10])
    np.testing.assert_allclose(distance_to_path(on, path), 0.0, atol=1e-12)
    c = 0.7
    left = np.c_[np.linspace(1, 9, 50), np.full(50, c)]  # parallel to the first segment
    d = distance_to_path(left, path)
    np.testing.assert_allclose(d, c)
    assert ppd_rmse(d) == pytest.approx(c)
    assert ppd_magics(d) == pytest.approx(math.sqrt(c))


def test_ppd_through_the_run_metrics_resamples_every_100_ms():
    times = np.arange(0.0, 10.0001, 0.05)  # 20 Hz recording
    T = len(times)
    pos = np.full((T, 2, 2), np.nan)
    pos[:, 0] = np.c_[times, np.zeros(T)]  # exactly on its path
    pos[40:, 1] = np.c_[times[40:], np.full(T - 40, 2.0)]  # offset by 2, spawns at t = 2 s
    paths = [np.array([[0.0, 0.0], [10.0, 0.0]])] * 2
    m = compute_run_metrics(pos, np.array([0.5, 0.5]), times, paths=paths)
    assert m.ppd_rmse_per_robot == pytest.approx((0.0, 2.0), abs=1e-12)
    # sqrt(mean|d|) turns rounding noise of 1e-16 m into 1e-8
    assert m.ppd_magics_per_robot == pytest.approx((0.0, math.sqrt(2.0)), abs=1e-6)
    devs = path_deviations(pos, times, paths, period=0.1)
    assert [len(d) for d in devs] == [101, 81]
    pooled = np.concatenate(devs)
    assert m.ppd_rmse == pytest.approx(math.sqrt(np.mean(pooled**2)))
    # mean and *sample* std (ddof 1, as magics' statistics.stdev) of the per-robot (0, 2)
    assert m.ppd_rmse_mean == pytest.approx(1.0) and m.ppd_rmse_std == pytest.approx(math.sqrt(2))


# -- magics' PPD: the closest projection onto the infinite lines ----------------------------


def _magics_script_distance(point, path):
    """The analysis script's formula, written out: lines y = a x + b through consecutive
    waypoints, the projection (x + a (y - b)) / (a² + 1), the closest projection's distance.
    (Undefined for vertical segments, like the script.)"""
    best = math.inf
    for (x1, y1), (x2, y2) in zip(path[:-1], path[1:], strict=True):
        a = (y2 - y1) / (x2 - x1)
        b = y1 - a * x1
        xp = (point[0] + a * (point[1] - b)) / (a * a + 1)
        best = min(best, math.hypot(point[0] - xp, point[1] - (a * xp + b)))
    return best


def test_ppd_lines_equals_the_scripts_formula_on_random_paths():
    rng = np.random.default_rng(4)
    for _ in range(20):
        path = np.cumsum(rng.normal(size=(5, 2)) * 5, axis=0)
        pts = rng.uniform(path.min(0) - 5, path.max(0) + 5, size=(30, 2))
        ours = distance_to_lines(pts, path)
        ref = [_magics_script_distance(p, path) for p in pts]
        np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=1e-9)


def test_ppd_lines_and_segments_on_hand_computed_cases():
    L = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])  # east, then north
    # a corner cut: (9, 1) is 1 m from both lines and 1 m from both segments
    assert distance_to_lines([[9.0, 1.0]], L)[0] == pytest.approx(1.0)
    assert distance_to_path([[9.0, 1.0]], L)[0] == pytest.approx(1.0)
    # beyond the first segment's start: (-3, 4) is 4 m from the first line (y = 0) but
    # 5 m from its segment (the end point (0, 0)); the second line x = 10 is 13 m away
    assert distance_to_lines([[-3.0, 4.0]], L)[0] == pytest.approx(4.0)
    assert distance_to_path([[-3.0, 4.0]], L)[0] == pytest.approx(5.0)
    # the goal overshoot: 2 m past the goal (10, 10) along the last segment lies on its line
    assert distance_to_lines([[10.0, 12.0]], L)[0] == pytest.approx(0.0)
    assert distance_to_path([[10.0, 12.0]], L)[0] == pytest.approx(2.0)
    # outside the corner, (12, -2): 2 m from both lines, 2√2 from the corner point
    assert distance_to_lines([[12.0, -2.0]], L)[0] == pytest.approx(2.0)
    assert distance_to_path([[12.0, -2.0]], L)[0] == pytest.approx(2 * math.sqrt(2))


def test_run_metrics_report_the_three_ppd_formulas():
    times = np.arange(0.0, 3.0001, 0.1)
    T = len(times)
    path = np.array([[0.0, 0.0], [2.0, 0.0]])
    pos = np.full((T, 1, 2), np.nan)
    pos[:, 0] = np.c_[times, np.full(T, 0.5)]  # 0.5 m off, overshooting the goal by 1 m
    m = compute_run_metrics(pos, np.array([0.5]), times, paths=[path])
    d_seg = np.hypot(np.maximum(times - 2.0, 0.0), 0.5)
    assert m.ppd_magics == pytest.approx(math.sqrt(0.5))  # on the line: 0.5 everywhere
    assert m.ppd_sqrt_mean_segment == pytest.approx(math.sqrt(d_seg.mean()))
    assert m.ppd_rmse == pytest.approx(math.sqrt(np.mean(d_seg**2)))
    assert math.isnan(m.ppd_magics_std)  # one robot: no sample std


def test_resample_interpolates_and_skips_gaps():
    times = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    track = np.array([[0, 0], [1, 0], [np.nan, np.nan], [3, 0], [4, 0]], float)
    out = resample(track, times, 0.125)
    # samples between 0.25 and 0.75 straddle the gap and are dropped
    np.testing.assert_allclose(out[:, 0], [0, 0.5, 1, 3, 3.5, 4])


def test_times_lengths_makespan():
    times = np.arange(11, dtype=float)
    pos = np.full((11, 2, 2), np.nan)
    pos[0:6, 0] = np.c_[np.arange(6) * 3.0, np.zeros(6)]  # 15 m in 5 s
    pos[3:11, 1] = np.c_[np.zeros(8), np.arange(8) * 4.0]  # 28 m in 7 s
    m = compute_run_metrics(pos, np.array([1.0, 1.0]), times)
    assert m.travel_times == (5.0, 7.0)
    assert m.path_lengths == pytest.approx((15.0, 28.0))
    assert m.makespan == 10.0
    assert math.isnan(m.ppd_rmse)


def test_run_metrics_is_json_friendly():
    pos, times = _head_on()
    world = Map.open((-20, 20, -20, 20), boxes=[(-1, 1, 5, 6)])
    paths = [np.array([[-10.0, 0.0], [10.0, 0.0]]), None]
    m = compute_run_metrics(pos, np.array([1.0, 1.0]), times, world=world, paths=paths)
    assert isinstance(m, RunMetrics)
    d = m.to_dict()
    text = json.dumps(d, allow_nan=False)
    back = json.loads(text)
    assert back["inter_robot_collisions"] == 1
    assert back["environment_collisions"] == 0
    assert back["ppd_rmse_per_robot"][0] == pytest.approx(0.0, abs=1e-12)
    assert back["ppd_rmse_per_robot"][1] is None
    assert back["inter_robot_events"][0][1:] == [0, 1]


def test_shape_errors():
    with pytest.raises(ValueError, match=r"\(T, N, 2\)"):
        inter_robot_collisions(np.zeros((3, 2)), np.ones(2))
    with pytest.raises(ValueError, match="radii"):
        inter_robot_collisions(np.zeros((3, 2, 2)), np.ones(3))
    with pytest.raises(ValueError, match="times"):
        compute_run_metrics(np.zeros((3, 2, 2)), np.ones(2), np.zeros(4))


# ----------------------------------------------------------------------------- jerk


def test_jerk_of_a_cubic_is_six_times_its_leading_coefficient():
    # p(t) = a t³ + b t² + c t + d per axis: d³p/dt³ = 6 a exactly, so |j|² = 36 |a|²
    times = np.arange(0.0, 5.0, 0.1)
    a, b, c = np.array([0.3, -0.2]), np.array([1.0, 0.5]), np.array([2.0, -1.0])
    track = a * times[:, None] ** 3 + b * times[:, None] ** 2 + c * times[:, None]
    sq = squared_jerk(track, times)
    assert sq.shape == (len(times) - 3,)
    np.testing.assert_allclose(sq, 36.0 * (a @ a), rtol=1e-6)
    assert mean_squared_jerk(track, times) == pytest.approx(36.0 * (a @ a), rel=1e-6)


def test_jerk_divided_differences_are_exact_on_a_non_uniform_grid():
    rng = np.random.default_rng(3)
    times = np.cumsum(rng.uniform(0.05, 0.2, 40))
    track = np.stack([2.0 * times**3 - times, -0.5 * times**3 + 4.0 * times**2], axis=1)
    np.testing.assert_allclose(squared_jerk(track, times), 36.0 * (4.0 + 0.25), rtol=1e-6)


def test_constant_velocity_and_constant_acceleration_have_zero_jerk():
    times = np.arange(0.0, 10.0, 0.1)
    line = np.array([1.0, 2.0]) + np.array([3.0, -4.0]) * times[:, None]
    parabola = line + np.array([0.5, 0.25]) * times[:, None] ** 2
    assert mean_squared_jerk(line, times) == pytest.approx(0.0, abs=1e-12)
    assert mean_squared_jerk(parabola, times) == pytest.approx(0.0, abs=1e-9)


def test_jerk_of_a_circle_at_constant_speed():
    # p = R (cos ωt, sin ωt): |d³p/dt³| = R ω³; the finite difference has O(dt²) error
    R, w, dt = 5.0, 0.8, 0.01
    times = np.arange(0.0, 6.0, dt)
    track = R * np.stack([np.cos(w * times), np.sin(w * times)], axis=1)
    assert mean_squared_jerk(track, times) == pytest.approx((R * w**3) ** 2, rel=1e-3)


def test_jerk_skips_windows_across_an_absence_and_needs_four_samples():
    times = np.arange(0.0, 2.0, 0.1)
    track = np.stack([times**3, np.zeros_like(times)], axis=1)
    track[8] = np.nan  # windows touching sample 8 are skipped
    sq = squared_jerk(track, times)
    assert len(sq) == len(times) - 3 - 4
    np.testing.assert_allclose(sq, 36.0, rtol=1e-6)
    assert math.isnan(mean_squared_jerk(track[:3], times[:3]))
    assert math.isnan(mean_squared_jerk(np.full((10, 2), np.nan), times[:10]))


def test_run_metrics_report_jerk_per_robot_mean_and_std():
    times = np.arange(0.0, 3.0, 0.1)
    pos = np.full((len(times), 3, 2), np.nan)
    pos[:, 0] = np.stack([times, 0 * times], 1)  # constant velocity: 0
    pos[:, 1] = np.stack([times**3, 10 + 0 * times], 1)  # cubic: 36
    pos[:, 2] = np.stack([20 + 2 * times**3, 20 + 0 * times], 1)  # 144
    m = compute_run_metrics(pos, np.ones(3), times)
    np.testing.assert_allclose(m.mean_squared_jerk_per_robot, [0.0, 36.0, 144.0], atol=1e-6)
    assert m.mean_squared_jerk_mean == pytest.approx(60.0, rel=1e-6)
    assert m.mean_squared_jerk_std == pytest.approx(np.std([0.0, 36.0, 144.0], ddof=1), rel=1e-6)
    assert "mean_squared_jerk_mean" in m.to_dict()
