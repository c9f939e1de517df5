"""The ORCA baseline (mode = "orca"): RVO2 robots on the same scenarios and global paths."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("pyrvo")

from gbp_gtsam import app  # noqa: E402
from gbp_gtsam.scenarios.config.scenario import ScenarioError, load_scenario  # noqa: E402
from gbp_gtsam.scenarios.runs import ScenarioRunner  # noqa: E402
from gbp_gtsam.scenarios.runs.metrics import compute_run_metrics, path_deviations  # noqa: E402
from gbp_gtsam.scenarios.simulation.orca import OrcaConfig, map_obstacles, orca_config  # noqa: E402
from gbp_gtsam.scenarios.world import Map  # noqa: E402


def _run(scenario, **orca):
    runner = ScenarioRunner(scenario, **orca)
    rec = runner.run()
    m = compute_run_metrics(rec.positions, rec.radii, rec.times, scenario.map, rec.paths)
    return runner, rec, m


def _min_pair_distance(positions: np.ndarray) -> float:
    best = math.inf
    for t in range(len(positions)):
        p = positions[t][~np.isnan(positions[t]).any(axis=1)]
        if len(p) > 1:
            d = np.linalg.norm(p[:, None] - p[None], axis=2)
            best = min(best, float(d[np.triu_indices(len(p), 1)].min()))
    return best


def test_circle_swap_at_low_density_arrives_without_collisions():
    s = load_scenario("circle").replace(mode="orca", robots__count=6)
    runner, rec, m = _run(s)
    assert all(r.arrived for r in runner.sim.robots) and len(runner.sim.robots) == 6
    assert m.inter_robot_collisions == 0
    # ORCA keeps the agents d_safe = 2.2 r apart (float32 rounding aside), more than 2 r
    assert _min_pair_distance(rec.positions) > 2.0 * s.robots.radius
    # every robot ends on its antipodal goal, within its radius
    last = rec.positions[-1]
    assert np.all(np.linalg.norm(last - rec.goals, axis=1) < s.robots.radius)
    # the speed limit is v_target (the recorded velocities are RVO2's)
    speed = np.linalg.norm(rec.velocities, axis=2)
    assert np.nanmax(speed) <= s.robots.v_target * (1 + 1e-5)


def test_junction_at_low_density_arrives_without_collisions():
    s = load_scenario("junction").replace(mode="orca", robots__count=12)
    runner, rec, m = _run(s)
    assert len(runner.sim.finished) == 12 and not runner.pending
    assert m.inter_robot_collisions == 0
    assert m.environment_collisions == 0 and m.wall_crossings == 0
    assert _min_pair_distance(rec.positions) > 2.0 * s.robots.radius


@pytest.mark.parametrize("seed", [1, 2])  # turning robots (seed 0 crosses straight)
def test_a_lone_robot_follows_its_global_path(seed):
    # alone, ORCA's velocity is the preferred one: straight at v_target to each waypoint,
    # switching within waypoint_threshold of it, so it stays within that of the path and
    # takes the path's length / v_target (minus the cut corners)
    s = load_scenario("junction_solo").replace(mode="orca", seed=seed)
    _, rec, m = _run(s)
    path = rec.paths[0]
    assert len(path) > 2  # the structured planner's path has corners
    dev = path_deviations(rec.positions, rec.times, rec.paths)[0]
    assert dev.max() <= s.tracking.waypoint_threshold + 1e-4
    length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    assert m.travel_times[0] == pytest.approx(length / s.robots.v_target, abs=1.0)
    assert m.environment_collisions == 0


def test_same_seed_same_trajectory_other_seed_other():
    s = load_scenario("junction").replace(mode="orca", robots__count=8, duration=20.0)
    a = ScenarioRunner(s).run()
    b = ScenarioRunner(s).run()
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.velocities, b.velocities)
    c = ScenarioRunner(s.replace(seed=1)).run()
    assert a.positions.shape != c.positions.shape or not np.array_equal(
        a.positions, c.positions, equal_nan=True
    )


def test_run_writes_the_same_outputs_with_orca_config_and_jerk(tmp_path):
    s = load_scenario("junction_solo").replace(mode="orca")
    m = app.run_scenario(s, tmp_path, progress=False, gif=False)  # with its pictures
    for f in ("metrics.json", "trajectories.csv", "paths.json", "trajectories.png", "view.html"):
        assert (tmp_path / f).is_file(), f
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["mode"] == "orca" and saved["robots_arrived"] == 1
    assert saved["config"]["mode"] == "orca"
    assert saved["orca"]["agent_radius"] == pytest.approx(1.1)
    assert saved["mean_squared_jerk_mean"] >= 0.0
    assert m.inter_robot_collisions == 0 and m.environment_collisions == 0


def test_map_obstacles_orientation():
    def area(v):
        x, y = v[:, 0], v[:, 1]
        return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))

    cw_triangle = [(0.0, 0.0), (0.0, 4.0), (3.0, 0.0)]
    world = Map.open([-10, 10, -10, 10], [cw_triangle], boxes=[(1, 2, 5, 7)], walled=True)
    polys = map_obstacles(world)
    assert len(polys) == 3
    box, tri, bounds = polys
    assert area(box) == pytest.approx(2.0) and area(tri) == pytest.approx(6.0)  # CCW
    assert area(bounds) == pytest.approx(-400.0)  # the region kept inside: clockwise
    junction = map_obstacles(Map.junction())
    assert len(junction) == 5 and all(area(p) > 0 for p in junction[:4])


def test_orca_config_from_scenario_and_errors():
    s = load_scenario("junction")
    c = orca_config(s)
    assert (c.radius, c.agent_radius, c.v_target, c.dt) == (1.0, 1.1, 5.0, 0.1)
    assert c.on_arrival == "despawn" and c.waypoint_threshold == 1.0
    with pytest.raises(ValueError, match="comms_failure = 0.3.*ORCA has no radios"):
        orca_config(s.replace(planning__comms_failure=0.3))
    with pytest.raises(ValueError, match="unknown option 'T_I'"):
        orca_config(s, T_I=3)
    with pytest.raises(ValueError, match="time_horizon = -1"):
        OrcaConfig(radius=1.0, agent_radius=1.1, v_target=1.0, time_horizon=-1.0)
    with pytest.raises(ScenarioError, match="mode = 'orc'"):
        s.replace(mode="orc")
