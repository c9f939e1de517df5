"""``robots.arrive_rule = "exit_line"``: a robot arrives when it crosses its exit's
cross-section (the segment across the exit corridor through its goal), however far from its
goal it crosses; not when it crosses the line outside the corridor, nor inward."""

import numpy as np
import pytest

from gbp_gtsam.scenarios.config.scenario import ScenarioError, load_scenario
from gbp_gtsam.scenarios.runs import ScenarioRunner
from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig, Simulator
from gbp_gtsam.scenarios.world import ExitLines

#: one exit: the line x = 30 m, corridor |y| <= 8 m, heading out along +x
EXIT = ExitLines(np.array([[30.0, 0.0]]), np.array([[1.0, 0.0]]), np.array([8.0]))
GOAL = [30.0, -4.0]  # on the line, on the lower half of the corridor


class Scripted(Simulator):
    """Each robot's plan is a constant velocity from its state (no GBP): the motion is a
    hand-built straight line, ``dt · v`` per timestep."""

    velocity = np.array([5.0, 0.0])

    def solve_timestep(self, links):
        t = self.t0 * self.steps
        out = []
        for r in self.robots:
            pos = r.state[:2] + t[:, None] * self.velocity
            out.append(np.concatenate([pos, np.tile(self.velocity, (self.K, 1))], 1))
        return np.stack(out)


def scripted(start, velocity=(5.0, 0.0), **kw):
    kw = {"radius": 1.0, "v_target": 5.0, "mode": "wt", "despawn": False, **kw}
    sim = Scripted(PlannerConfig(**kw))
    sim.velocity = np.asarray(velocity, float)
    if kw.get("arrive_rule") == "exit_line":
        sim.set_exits(EXIT)
    sim.spawn(start, GOAL)
    return sim


def steps_to_arrive(sim, steps=40):
    """The 1-based timestep at which the robot arrived (None: not within ``steps``)."""
    rob = sim.robots[0]
    for k in range(1, steps + 1):
        sim.step()
        if rob.arrived:
            return k
    return None


def test_a_robot_on_the_far_half_arrives_on_crossing():
    # from x = 20.25 at 0.5 m per step: 29.75 after step 19, 30.25 after step 20
    sim = scripted([20.25, 5.0], arrive_rule="exit_line")
    assert steps_to_arrive(sim) == 20
    rob = sim.robots[0]
    assert rob.arrived_at == pytest.approx(2.0)
    assert rob.state[0] == pytest.approx(30.25)
    # it crossed 9 m from its goal: the goal rule with the junction's old 4 m never fires
    assert np.linalg.norm(rob.state[:2] - GOAL) > 9.0
    goal_rule = scripted([20.25, 5.0], arrive_tol=4.0)
    assert steps_to_arrive(goal_rule) is None


def test_a_robot_short_of_the_line_has_not_arrived():
    sim = scripted([10.25, 5.0], arrive_rule="exit_line")
    for _ in range(39):  # 10.25 + 39 · 0.5 = 29.75 m: not yet across
        sim.step()
        assert not sim.robots[0].arrived
    sim.step()
    assert sim.robots[0].arrived


def test_crossing_outside_the_corridor_or_inward_does_not_count():
    outside = scripted([20.25, 8.5], arrive_rule="exit_line")  # |y| = 8.5 > 8
    assert steps_to_arrive(outside) is None
    assert outside.robots[0].state[0] > 30.0  # it did cross the line's extension
    inward = scripted([40.25, 5.0], velocity=(-5.0, 0.0), arrive_rule="exit_line")
    assert steps_to_arrive(inward) is None
    assert inward.robots[0].state[0] < 30.0


def test_an_arrived_robot_leaves_with_despawn():
    sim = scripted([27.25, 0.0], arrive_rule="exit_line", despawn=True)
    for _ in range(6):  # across after step 6 (27.25 + 3.0)
        sim.step()
    assert not sim.robots and [r.rid for r in sim.finished] == [0]


def test_the_cross_section_is_a_segment():
    """Where a step crosses the line decides: a diagonal step entering the corridor's width
    on the line counts, one leaving it before the line does not (hand-computed points)."""
    e = np.zeros(4, dtype=np.int64)
    before = np.array([[29.0, 8.5], [29.0, 7.5], [29.0, 0.0], [30.0, 0.0]])
    after = np.array([[31.0, 6.5], [31.0, 9.5], [30.0, 0.0], [31.0, 0.0]])
    # crossings at y = 7.5 (in), 8.5 (out); on the line from inside (in); from on the line
    # (not from strictly inside: not a crossing)
    assert EXIT.crossed(e, before, after).tolist() == [True, False, True, False]
    assert EXIT.crossed(np.full(4, -1), before, after).tolist() == [False] * 4
    assert EXIT.of_goals(np.array([GOAL, [30.0, 8.0], [30.0, 8.1], [30.1, 0.0]])).tolist() == [
        0, 0, -1, -1
    ]


def test_the_junction_exits_are_its_four_border_lines():
    """The 100 m junction tile with a 16 m corridor: lines at x, y = ±42 m (half a corridor
    inside the border), 8 m either side of the centre line, pointing out."""
    ex = load_scenario("junction").map.exit_lines()
    pts = {tuple(np.round(p, 9)) for p in ex.points}
    assert pts == {(42.0, 0.0), (-42.0, 0.0), (0.0, 42.0), (0.0, -42.0)}
    assert np.allclose(ex.directions, ex.points / 42.0)
    assert np.all(ex.half_widths == 8.0)


def test_two_robots_sharing_a_goal_both_leave():
    """The issue's case: docs/guide.md's WT junction (10 robots, γ = 0.3) sends robots 3
    and 8 to the same exit point; with the goal rule (4 m) they ended at rest 4.9 m from it
    ("stuck near goal"); with the exit line both leave and every robot arrives."""
    sc = load_scenario("junction").replace(mode="wt", robots__count=10,
                                           planning__comms_failure=0.3)
    runner = ScenarioRunner(sc)
    runner.run(None, None, False)
    goals = {rid: tuple(s.goal) for rid, s in runner.spawns.spawned.items()}
    assert goals[3] == goals[8]
    done = {r.rid: r for r in runner.sim.finished}
    assert sorted(done) == list(range(10))
    assert all(r.arrived for r in done.values())


@pytest.mark.slow
def test_the_goal_rule_leaves_the_shared_goal_pair_stuck():
    """The same run with the old rule (arrive_tol = 4 m): robots 3 and 8 do not arrive."""
    sc = load_scenario("junction").replace(mode="wt", robots__count=10,
                                           planning__comms_failure=0.3,
                                           robots__arrive_rule="goal", robots__arrive_tol=4.0)
    runner = ScenarioRunner(sc)
    runner.run(None, None, False)
    stuck = sorted(r.rid for r in runner.sim.robots if not r.arrived)
    assert stuck == [3, 8]


def first_crossing(rec, i):
    """When robot ``i`` of a junction run first stands on or past its exit's line inside
    the corridor, read from its recorded positions alone: its goal's coordinate of ±42 m
    names the axis and side (lines at ±42 m, corridor half-width 8 m)."""
    g = np.asarray(rec.goals[i], float)
    axis = int(np.argmax(np.abs(g)))
    side = np.sign(g[axis])
    p = rec.positions[:, i]
    past = (side * p[:, axis] >= 42.0) & (np.abs(p[:, 1 - axis]) <= 8.0)
    k = np.flatnonzero(past)
    return None if not k.size else round(float(rec.times[k[0]]), 9)


def arrivals(runner):
    sim = runner.sim
    return {r.rid: r.arrived_at for r in [*sim.robots, *sim.finished] if r.arrived}


def small_junction(mode="pt", **kw):
    kw = {"robots__count": 3, "duration": 40.0, **kw}
    return load_scenario("junction").replace(mode=mode, robots__despawn=False, **kw)


@pytest.mark.parametrize("mode", ["pt", "orca"])
def test_gbp_and_orca_arrive_where_their_trajectories_cross(mode):
    """Every robot's arrival time is the first recorded time it stands past its exit's
    line (despawn off: the positions after the crossing are recorded), for the GBP
    simulator and ORCA alike."""
    runner = ScenarioRunner(small_junction(mode))
    rec = runner.run(None, None, False)
    got = arrivals(runner)
    assert len(got) >= 2  # (an arrived robot parks past its line: one behind it may wait)
    for i in range(rec.positions.shape[1]):  # arrived exactly when, and only if, it crossed
        assert got.get(i) == first_crossing(rec, i), i


@pytest.mark.slow
def test_the_per_robot_runtime_keeps_the_rule():
    """The per-robot runtime arrives exactly as the batched simulator does (the same
    arithmetic). Slow (about 25 s); the Zenoh runtime's test, in the default run, runs the
    same per-robot simulators in processes."""
    from gbp_gtsam.runtime.local import per_robot_simulator

    batched = ScenarioRunner(small_junction())
    batched.run(None, None, False)
    local = ScenarioRunner(small_junction(), simulator=per_robot_simulator)
    local.run(None, None, False)
    assert arrivals(local) == arrivals(batched) and len(arrivals(batched)) >= 2


def test_the_lm_solver_keeps_the_rule():
    """The joint LM solver's robots arrive where their own trajectories cross."""
    lm = ScenarioRunner(small_junction(robots__count=2), solver="lm")
    rec = lm.run(None, None, False)
    got = arrivals(lm)
    assert got and all(got[i] == first_crossing(rec, i) for i in got)


def test_the_zenoh_runtime_keeps_the_rule(tmp_path):
    pytest.importorskip("zenoh")
    from gbp_gtsam.runtime.scenario import run_scenario_on

    sc = small_junction(robots__count=2, duration=30.0)
    batched = ScenarioRunner(sc)
    batched.run(None, None, False)
    report = run_scenario_on("zenoh", sc, tmp_path, progress=False, gif=False)
    got = {x.rid: x.arrival_time for x in report.robot_status if x.arrived}
    assert got == arrivals(batched) and len(got) == report.robots_arrived >= 1


# -- refusals --------------------------------------------------------------------------
def test_the_rule_is_refused_off_the_maps_exits():
    with pytest.raises(ScenarioError, match=r"robots.arrive_rule = 'exit_line': the map has "
                                            r"no exit cross-sections"):
        load_scenario("circle").replace(robots__arrive_rule="exit_line")
    with pytest.raises(ScenarioError, match=r"arrive_rule = 'exit_line': robots.goals: goal "
                                            r"\(0.00, 0.00\) m lies on no exit"):
        load_scenario("junction").replace(
            robots__layout="explicit", robots__count=1, robots__starts=[[-42.0, -4.0]],
            robots__goals=[[0.0, 0.0]],
        )
    with pytest.raises(ScenarioError, match=r"robots.arrive_variable = 2: applies to "
                                            r"robots.arrive_rule = 'goal' only"):
        load_scenario("junction").replace(robots__arrive_variable=2)
    with pytest.raises(ScenarioError, match=r"robots.arrive_rule = 'exit': expected one of "
                                            r"goal, exit_line"):
        load_scenario("junction").replace(robots__arrive_rule="exit")
    # the junction's goals on its exits: accepted, also as explicit points on a line
    load_scenario("junction").replace(
        robots__layout="explicit", robots__count=1, robots__starts=[[-42.0, -4.0]],
        robots__goals=[[42.0, 4.0]],
    )


def test_the_simulators_refuse_a_robot_without_an_exit():
    from gbp_gtsam.scenarios.simulation.orca import OrcaConfig, OrcaSimulator

    sim = Simulator(PlannerConfig(radius=1.0, mode="wt", arrive_rule="exit_line"))
    with pytest.raises(ValueError, match="no exit cross-sections"):
        sim.spawn([0.0, 0.0], GOAL)
    sim.set_exits(EXIT)
    with pytest.raises(ValueError, match=r"goal \[31.0, 0.0\] m lies on no exit"):
        sim.spawn([0.0, 0.0], [31.0, 0.0])
    sim.spawn([0.0, 0.0], GOAL)
    with pytest.raises(ValueError, match="before the first spawn"):
        sim.set_exits(EXIT)
    with pytest.raises(ValueError, match="OrcaConfig.arrive_rule = 'line'"):
        OrcaConfig(radius=1.0, agent_radius=1.0, v_target=1.0, arrive_rule="line")
    pytest.importorskip("pyrvo")
    orca = OrcaSimulator(OrcaConfig(radius=1.0, agent_radius=1.0, v_target=1.0,
                                    arrive_rule="exit_line"))
    with pytest.raises(ValueError, match="no exit cross-sections"):
        orca.spawn([0.0, 0.0], GOAL)
    with pytest.raises(ValueError, match="ExitLines: expected unit directions"):
        ExitLines(np.array([[0.0, 0.0]]), np.array([[2.0, 0.0]]), np.array([1.0]))
