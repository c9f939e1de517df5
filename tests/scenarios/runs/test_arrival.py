"""When a robot has arrived: its current state (default) or one of its planned variables
(``robots.arrive_variable``, magics' ``finished-when-intersects: variable k``) within
``robots.arrive_tol`` of its goal."""

import numpy as np
import pytest

from gbp_gtsam.scenarios.config.scenario import ScenarioError, load_scenario
from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig, Simulator


def lone(**kw):
    sim = Simulator(PlannerConfig.gbpplanner_circle(horizon=4.0, **kw))
    sim.spawn([-20.0, 0.0], [20.0, 0.0])
    return sim


def run_until_arrived(sim, k, tol, steps=400):
    """Step ``sim`` until its robot arrives; after each step check the rule from the
    robot's own state (k = 0) or from the plan the step moved it by (its ``mean``, which
    the move leaves as planned). Returns the step of arrival and the robot's state then."""
    rob = sim.robots[0]
    for step in range(steps):
        sim.step()
        where = rob.state[:2] if k == 0 else rob.mean[k, :2]
        # arrival on exactly the first step where the named point is within tol
        assert rob.arrived == (np.linalg.norm(where - rob.goal) < tol), step
        if rob.arrived:
            return step, rob.state.copy()
    raise AssertionError("never arrived")


def test_arrival_reads_the_named_variable():
    tol = 3.0
    s0, x0 = run_until_arrived(lone(arrive_tol=tol, despawn=False), 0, tol)
    sim = lone(arrive_tol=tol, despawn=False, arrive_variable=5)
    t5 = sim.dts[:5].sum()  # variable 5 plans t5 s ahead
    s5, x5 = run_until_arrived(sim, 5, tol)
    assert np.linalg.norm(x0[:2] - [20.0, 0.0]) < tol
    # variable 5 reaches the goal before the robot does: the robot is still short of it,
    # by about the distance it covers in t5 at its speed (the plan decelerates near the
    # goal, so at most that), and arrives earlier
    assert s5 < s0
    short = np.linalg.norm(x5[:2] - [20.0, 0.0])
    assert short > tol
    assert short < tol + t5 * np.linalg.norm(x5[2:]) + 0.5


def test_arrival_variable_beyond_the_horizon_is_refused():
    cfg = PlannerConfig.gbpplanner_circle(horizon=4.0)
    K = Simulator(cfg).K
    PlannerConfig.gbpplanner_circle(horizon=4.0, arrive_variable=K - 1)  # the horizon state
    expected = rf"robots.arrive_variable = {K}: expected 0 to {K - 1}"
    with pytest.raises(ScenarioError, match=expected):
        PlannerConfig.gbpplanner_circle(horizon=4.0, arrive_variable=K)
    with pytest.raises(ScenarioError, match="robots.arrive_variable = -1"):
        PlannerConfig.gbpplanner_circle(arrive_variable=-1)


def test_scenario_refuses_an_arrival_variable_beyond_its_horizon():
    sc = load_scenario("complex")
    assert (sc.robots.arrive_tol, sc.robots.arrive_variable) == (10.0, 5)
    with pytest.raises(ScenarioError, match=r"robots.arrive_variable = 500: expected 0 to \d+"):
        sc.replace(robots__arrive_variable=500)


def test_complex_robots_leave_before_their_goal():
    """The collaborative complex scenario finishes a robot as magics does: 10 m from the
    goal, read at variable 5; every arrival happens short of the goal."""
    from gbp_gtsam.scenarios.runs import ScenarioRunner

    sc = load_scenario("complex").replace(robots__count=3, duration=60.0, mode="wt")
    runner = ScenarioRunner(sc, None, None)
    rec = runner.run(None, None, False)
    assert len(runner.sim.finished) == 3
    for i in range(3):
        present = np.flatnonzero(~np.isnan(rec.positions[:, i, 0]))
        last = rec.positions[present[-1], i, :2]
        d = np.linalg.norm(last - np.asarray(rec.goals[i]))
        assert 1.0 < d < 10.0 + 5.0, (i, d)


def test_orca_reads_the_same_rule_at_its_predicted_position():
    """ORCA has no planned variables: it reads variable k's moment from its constant
    velocity, k's time ahead. Complex: r = 1 m, v = 7 m/s, so t0 = 1/14 s; variable 5 is
    step 7 (steps 0, 1, 2, 3, 5, 7, ...), i.e. 0.5 s ahead."""
    from gbp_gtsam.scenarios.simulation.orca import orca_config

    c = orca_config(load_scenario("complex"))
    assert c.arrive_tol == 10.0
    assert c.arrive_lead == pytest.approx(0.5, abs=1e-12)
    solo = orca_config(load_scenario("complex_solo"))
    assert (solo.arrive_tol, solo.arrive_lead) == (None, 0.0)
    # the junction's exit rule reaches ORCA too: its robots leave across their exit's line
    junction = orca_config(load_scenario("junction"))
    assert (junction.arrive_rule, junction.arrive_tol) == ("exit_line", None)
    assert orca_config(load_scenario("complex")).arrive_rule == "goal"
    with pytest.raises(ValueError, match="arrive_lead = -1"):
        type(c)(radius=1.0, agent_radius=1.0, v_target=1.0, arrive_lead=-1.0)
