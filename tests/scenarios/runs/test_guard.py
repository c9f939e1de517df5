"""Robots never diverge silently: root-cause regressions, the guard, and scenario checks.

Each regression runs the configuration that diverged before its fix twice: with the fix
switched off (it must still diverge, so the test can fail) and with the default (it must
not). The scenario-level check runs the paper's scenarios at sizes where robots meet.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import ScenarioRunner, run_scenario
from gbp_gtsam.scenarios.runs.metrics import wall_crossings
from gbp_gtsam.scenarios.simulation.guard import Guard, RobotStateWarning

#: The loop these regressions were found in (before the references' loop choices became
#: the defaults): robots start at their target speed, the horizon arrives exactly on its
#: waypoints, no tracking delay, new links need both radios, obstacle distances from the
#: robots' centres.
LOOP_2026_12 = dict(
    start_at_rest=False,
    horizon_speed="arrive",
    tracking_delay=0,
    link_handshake=True,
    obstacle_from="centre",
    tracking_switch="radius_or_passed",  # the default until 2026-12-24
)


def _drive(scenario, steps, **planner):
    """Run ``steps`` timesteps; the largest speed of any robot's state and of any horizon
    variable (m/s), and the runner."""
    run = ScenarioRunner(scenario, **planner)
    run.start()
    state = plan = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotStateWarning)
        for _ in range(steps):
            run.step()
            for r in run.sim.robots:
                state = max(state, float(np.hypot(*r.state[2:])))
                plan = max(plan, float(np.hypot(r.mean[:, 2], r.mean[:, 3]).max()))
    return state, plan, run


# -- root causes --------------------------------------------------------------------------

#: the junction as these failures were found (before the two-way entries of 2026-12-18):
#: each side's dead end both spawn and goal point, arrival within the robot's radius
OLD_JUNCTION = {"robots__layout": "dead-ends", "robots__arrive_tol": None, "robots__two_way": False,
                "robots__arrive_rule": "goal"}


def test_rounding_noise_in_beliefs_no_longer_drives_spawning_robots():
    """Junction WT, 40 robots: with the new robots' chains not warm-started, beliefs made of
    low-rank messages are numerically full rank with noise directions; solving them sent
    horizon variables to 54 m/s (10.8 v) right after spawning."""
    sc = load_scenario("junction").replace(mode="wt", robots__count=40, seed=0, **OLD_JUNCTION)
    v = sc.robots.v_target
    _, plan_noise, _ = _drive(sc, 80, warm_start=False, rank_tolerance=0.0, **LOOP_2026_12)
    _, plan_fixed, _ = _drive(sc, 80, warm_start=False, **LOOP_2026_12)
    assert plan_noise > 5 * v
    assert plan_fixed < 2 * v


@pytest.mark.slow  # (a root cause of 2026-12; 30-55 s: the slow run)
def test_new_robots_solve_their_own_chain_before_planning():
    """Complex map, collaborative RRT* with PT, the references' loop (horizon not leashed,
    first-step motion): a robot spawned at t = 16 s with zero messages let its tracking
    factors, relinearised at every update, pull its middle variables to 169 m/s within a
    timestep. Warm-started (its anchored chain solved first), it does not."""
    sc = load_scenario("complex").replace(
        mode="pt", planner="rrtstar", robots__count=16, seed=0, duration=60.0,
        robots__two_way=False,  # dead ends as they were: spawn and goal at the centre
        robots__arrive_tol=None, robots__arrive_variable=0,  # arrival at the goal itself
    )
    v = sc.robots.v_target
    refs = dict(horizon_leash=0.0, motion="first_step", **LOOP_2026_12)
    _, plan_cold, _ = _drive(sc, 165, warm_start=False, **refs)
    _, plan_warm, _ = _drive(sc, 165, **refs)
    assert plan_cold > 5 * v
    assert plan_warm < 2 * v


def test_long_timesteps_follow_the_plan():
    """dt = 3 s (30 time units t0): extrapolating the plan's first step reached 1e27 m/s;
    following the plan through its variables stays bounded."""
    sc = load_scenario("junction").replace(
        robots__count=20, seed=0, planning__dt=3.0, **OLD_JUNCTION
    )
    v = sc.robots.v_target
    state_first, _, _ = _drive(sc, 20, motion="first_step", **LOOP_2026_12)
    state_plan, _, run = _drive(sc, 20, **LOOP_2026_12)
    assert not np.isfinite(state_first) or state_first > 1e3 * v
    assert state_plan < 4 * v


@pytest.mark.slow  # (a root cause of 2026-12; 30-55 s: the slow run)
def test_the_horizon_waits_for_a_slowed_robot():
    """Junction PT at γ = 0.7: robots slowed by others fell 45 m behind their horizon state
    and then raced at 2.2 v to catch it (the references' horizon never waits)."""
    sc = load_scenario("junction").replace(
        mode="pt", robots__count=40, seed=0, duration=40.0, planning__comms_failure=0.7,
        **OLD_JUNCTION,
    )
    v = sc.robots.v_target
    loose, _, _ = _drive(sc, 220, horizon_leash=0.0, **LOOP_2026_12)  # > 2 v at t = 20.8 s
    leashed, _, _ = _drive(sc, 220, **LOOP_2026_12)
    assert loose > 2 * v
    assert leashed <= 2 * v


def test_the_obstacle_factor_counts_its_distance_from_the_robots_edge():
    """complex_solo has the paper's 2 m robots: an obstacle factor active within 2 m of the
    robot's *centre* only woke once the robot touched the wall (3 environment collisions
    on seed 0's RRT* path, which keeps 2.07 m from the walls); from its edge, none."""
    sc = load_scenario("complex_solo").replace(mode="wt", seed=0, robots__two_way=False)
    centre = run_scenario(sc, None, progress=False,
                          planner={"obstacle_from": "centre"})
    edge = run_scenario(sc, None, progress=False)
    assert centre.environment_collisions > 0
    assert edge.environment_collisions == 0 and edge.robots_arrived == 1


# -- the guard ----------------------------------------------------------------------------


def test_guard_flags_once_per_robot_and_flag_with_the_value():
    g = Guard(speed_factor=3.0, bounds=(0.0, 10.0, 0.0, 10.0), margin=1.0)
    states = np.array([[5, 5, 1, 0], [5, 5, 31, 0], [12, 5, 0, 0], [np.nan, 5, 0, 0]], float)
    means = np.zeros((4, 3, 4))
    with pytest.warns(RobotStateWarning) as rec:
        new = g.check(1.0, [0, 1, 2, 3], states, means, v_target=10.0)
    assert {(e.rid, e.flag) for e in new} == {(1, "diverged"), (2, "off_map"), (3, "non_finite")}
    assert len(rec) == 3
    assert next(e for e in new if e.rid == 1).value == pytest.approx(31.0)
    assert next(e for e in new if e.rid == 2).value == pytest.approx(2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no second warning for the same robots
        assert g.check(2.0, [0, 1, 2, 3], states, means, v_target=10.0) == []
    assert g.flagged == [1, 2, 3]
    assert g.max_speed[1] == pytest.approx(31.0)
    assert 3 not in g.max_speed  # no speed of a non-finite state


def test_guard_rejects_bad_settings():
    with pytest.raises(ValueError, match="speed_factor"):
        Guard(speed_factor=0.0)
    with pytest.raises(ValueError, match="margin"):
        Guard(margin=-1.0)


def test_flagged_run_is_reported_in_metrics_and_the_cli_exit_code(tmp_path):
    """A guard that calls 0.5 v non-physical flags every moving robot: the run says so."""
    from gbp_gtsam.cli import EXIT_FLAGGED, EXIT_NOT_ARRIVED, main

    sc = load_scenario("junction").replace(robots__count=4, duration=3.0)
    with pytest.warns(RobotStateWarning):
        m = run_scenario(sc, None, progress=False, planner={"guard_speed_factor": 0.5})
    assert m.robots_flagged == 4 and m.flags["diverged"] == 4
    assert m.max_speed == max(s.max_speed for s in m.robot_status)
    assert all("diverged" in s.flags for s in m.robot_status)
    assert len(m.guard["events"]) == 4
    out = tmp_path / "run"
    args = ["run", "junction", "--robots", "3", "--duration", "2", "--no-gif", "--no-progress"]
    strict = ["--set", "planning.guard_speed_factor=0.5"]
    with pytest.warns(RobotStateWarning):  # (on purpose: the strict guard flags them)
        assert main([*args, "--out", str(out), *strict]) == EXIT_FLAGGED
    saved = json.loads((out / "metrics.json").read_text())
    assert saved["robots_flagged"] == 3
    # accepted: the exit code says only that the robots have not arrived in 2 s
    with pytest.warns(RobotStateWarning):
        assert main([*args, "--out", str(out), *strict, "--accept-flagged"]) == EXIT_NOT_ARRIVED
    assert main([*args, "--out", str(out)]) == EXIT_NOT_ARRIVED


def test_gbp_divergence_stops_the_run_and_keeps_what_was_simulated(monkeypatch):
    from gbp_gtsam.scenarios.simulation import simulator as simmod
    from gbp_gtsam.solvers.engine import GBPDivergenceError

    sc = load_scenario("junction").replace(robots__count=3, duration=5.0)
    orig = simmod.Simulator.solve_timestep

    def failing(self, links):
        if self.step_index == 7:
            raise GBPDivergenceError("mean of 5 became non-finite", keys=(5,))
        return orig(self, links)

    monkeypatch.setattr(simmod.Simulator, "solve_timestep", failing)
    with pytest.warns(RobotStateWarning, match="not finite"):
        m = run_scenario(sc, None, progress=False)
    assert m.outcome == "diverged" and "t = 0.7" in m.error
    assert m.steps == 7  # the seven finished timesteps are kept
    assert m.flags["non_finite"] == 1


def test_wall_crossings_counts_a_jump_through_a_wall():
    sc = load_scenario("complex")
    world = sc.map
    xmin, xmax, ymin, ymax = world.bounds
    # a free point, then one across the nearest wall: find a pair by sampling
    rng = np.random.default_rng(0)
    pts = rng.uniform([xmin, ymin], [xmax, ymax], size=(4000, 2))
    free = pts[~world.collides_circle(pts, 0.5)]
    a = free[0]
    far = free[np.linalg.norm(free - a, axis=1) > 30]
    b = next(q for q in far if world.segment_distance(a[None], q[None])[0] == 0.0)
    near = free[(np.linalg.norm(free - a, axis=1) > 0) & (np.linalg.norm(free - a, axis=1) < 5)]
    c = next(q for q in near if world.segment_clear(a[None], q[None])[0])
    pos = np.array([[a, a], [b, c]])  # robot 0 jumps through a wall, robot 1 moves freely
    n, events = wall_crossings(pos, world, np.array([0.0, 0.1]))
    assert n == 1 and events == [(0.1, 0)]


# -- the paper's scenarios where robots meet ----------------------------------------------

#: RRT* paths in the complex map: undamped, a robot's chain that cuts a corner through a wall
#: oscillates between its obstacle factors' activation states (the hinge limit cycle of
#: tests/scenarios/test_frozen.py, in operation): middle variables jumped 30 m in one
#: timestep and a robot reached 2.4 v (seed 2, WT). Damping the obstacle messages settles
#: it (1.4 v, more robots arrive); the paper's default stays undamped, so these runs are
#: checked against 2 v with the obstacle messages damped and against the guard (3 v) without.
RRT_DAMPED = {"obstacle_damping": 0.5}

CHECKS = [
    ("junction", dict(mode="wt", robots__count=40, planning__comms_failure=0.0), 400, {}),
    ("junction", dict(mode="pt", robots__count=40, planning__comms_failure=0.0), 400, {}),
    ("junction", dict(mode="wt", robots__count=40, planning__comms_failure=0.7), 400, {}),
    ("junction", dict(mode="pt", robots__count=40, planning__comms_failure=0.7), 400, {}),
    ("complex", dict(mode="pt", planner="rrtstar", robots__count=16), 600, RRT_DAMPED),
    ("complex", dict(mode="wt", planner="rrtstar", robots__count=16), 600, RRT_DAMPED),
    ("complex", dict(mode="pt", planner="sp", robots__count=16), 600, {}),
    ("complex", dict(mode="wt", planner="sp", robots__count=16), 600, {}),
]


def _check_physical(name, overrides, steps, seed, planner=None, factor=2.0):
    sc = load_scenario(name).replace(seed=seed, **overrides)
    m = run_scenario(sc, None, steps=steps, progress=False, planner=planner)
    v = sc.robots.v_target
    assert m.outcome == "completed"
    assert m.robots_flagged == 0, m.guard["events"]
    assert m.max_speed <= factor * v, (m.max_speed, v)
    assert m.wall_crossings == 0, m.wall_crossing_events
    return m


@pytest.mark.parametrize(
    "name, overrides, steps, planner", [CHECKS[3], (*CHECKS[4][:2], 300, RRT_DAMPED)]
)
def test_paper_scenarios_stay_physical(name, overrides, steps, planner):
    """The default run's sample of the check below: the densest junction case, and the
    complex map's collaborative RRT* with PT over its first 30 s (most spawns)."""
    _check_physical(name, overrides, steps, 0, planner)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("name, overrides, steps, planner", CHECKS)
def test_paper_scenarios_stay_physical_over_seeds(name, overrides, steps, planner, seed):
    """Junction WT/PT at γ 0 and 0.7 with 40 robots, complex RRT* and SP with 16: no robot
    above 2 v, no centre through a wall, nothing flagged, over several seeds."""
    _check_physical(name, overrides, steps, seed, planner)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("mode", ["wt", "pt"])
def test_undamped_rrt_star_runs_stay_below_the_guard(mode, seed):
    """The same RRT* runs undamped (the paper's default): below the guard's 3 v, never
    flagged, never through a wall (see RRT_DAMPED for why not below 2 v)."""
    over = dict(mode=mode, planner="rrtstar", robots__count=16)
    _check_physical("complex", over, 600, seed, factor=3.0)
