import numpy as np
import pytest

from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig, Simulator, solve_joint


def head_on(**kw):
    sim = Simulator(PlannerConfig.gbpplanner_circle(**kw))
    sim.spawn([-10, 0.0], [10, 0.0])
    sim.spawn([10, 0.05], [-10, 0.05])
    return sim


@pytest.mark.slow
def test_head_on_pass_without_collision():
    sim = head_on()
    closest = np.inf
    for _ in range(150):
        sim.step()
        a, b = (r.state[:2] for r in sim.robots)
        closest = min(closest, float(np.linalg.norm(a - b)))
    assert closest > 2 * sim.cfg.robots.radius
    assert all(r.arrived for r in sim.robots)


@pytest.mark.parametrize("handshake", [True, False])
def test_gamma_one_stale_and_ignoring(handshake):
    """All radios off: with a handshake no inter-robot factor is created; without one (the
    references) the copies exist but never hear their partner, so they send nothing.
    Either way each robot moves as if alone."""
    sim = head_on(comms_failure=1.0, horizon=4.0, link_handshake=handshake)
    for _ in range(5):
        sim.step()
    assert sim.inter_robot_copies == (0 if handshake else 2 * (sim.K - 1))
    free = Simulator(PlannerConfig.gbpplanner_circle(horizon=4.0))
    free.spawn([-10, 0.0], [10, 0.0])
    for _ in range(5):
        free.step()
    assert np.allclose(sim.robots[0].state, free.robots[0].state, atol=1e-12)


def test_radio_off_keeps_stale_external_messages():
    sim = head_on(horizon=4.0)
    for _ in range(3):
        sim.step()
    ir = sim.engine.groups[-1]
    assert ir.g.size > 0
    cfg = sim.cfg
    sim.cfg = PlannerConfig(**{**cfg.__dict__, "comms_failure": 1.0})
    before_inc, seen = sim.received()  # what each copy heard last
    assert ir.g.size == before_inc.shape[1] == seen.shape[0]
    sim.step()
    ir2 = sim.engine.groups[-1]
    assert ir2.g.size == ir.g.size and not ir2.active.any()  # nobody heard anything new
    after = sim.engine.classes[0].inc[:, ir2.off[1] + np.arange(ir2.g.size)]
    assert np.array_equal(before_inc, after)
    assert np.array_equal(seen, ir2.g.params["seen"])
    inc_now, seen_now = sim.received()
    assert np.array_equal(before_inc, inc_now) and np.array_equal(seen, seen_now)


def test_determinism():
    runs = []
    for _ in range(2):
        sim = head_on(comms_failure=0.3, horizon=4.0, seed=7)
        for _ in range(8):
            sim.step()
        runs.append(np.array(sim.trajectory))
    assert np.array_equal(runs[0], runs[1])


def test_gbp_fixed_point_matches_joint_lm():
    sim = Simulator(
        PlannerConfig.gbpplanner_circle(
            horizon=3.0, internal_iterations=200, external_iterations=200, sigma_inter_robot=0.05
        )
    )
    sim.spawn([-1.5, 0.0], [4, 0.0])
    sim.spawn([1.5, 0.3], [-4, 0.3])
    sim.spawn([0.0, -2.5], [0.0, 4])
    sim.plan()  # one timestep of many iterations, anchors fixed: a static problem
    graph, values = sim.joint_graph(np.stack([r.mean for r in sim.robots]))
    gbp = sim.means_from_values(values)
    lm = sim.means_from_values(solve_joint(graph, values))
    assert sim.engine.groups[-1].active.any()
    assert np.abs(gbp - lm).max() < 1e-4


def test_bad_input():
    with pytest.raises(ValueError, match="comms_failure"):
        PlannerConfig.gbpplanner_circle(comms_failure=1.5)
    with pytest.raises(ValueError, match=r"planning\.schedule = 'nope': expected one of inter"):
        PlannerConfig.gbpplanner_circle(schedule="nope")
    sim = Simulator(PlannerConfig.gbpplanner_circle())
    sim.spawn([0, 0], [5, 5])
    with pytest.raises(ValueError, match="overlaps robot 0"):
        sim.spawn([0.5, 0], [5, 5])


def test_record_gap_and_centralised_mode():
    sim = head_on(horizon=3.0, record_gap=True)
    for _ in range(8):  # robots start at rest: 8 timesteps to move 0.3 m
        sim.step()
    assert len(sim.gaps) == 8 and all(np.isfinite(sim.gaps))
    assert len(sim.gaps_velocity) == 8 and all(np.isfinite(sim.gaps_velocity))
    lm = head_on(horizon=3.0, solver="lm")
    for _ in range(8):
        lm.step()
    # LM replaces GBP inside the same loop; both move the robots toward their goals
    assert lm.robots[0].state[0] > -10 + 0.3
    assert abs(lm.robots[0].state[0] - sim.robots[0].state[0]) < 0.5
