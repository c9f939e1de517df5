"""The planner's timestep parts on their own: links and radios, motion, the joint graph, and
the run's simulator factory (``build_team``), each against a closed form or a brute force."""

import numpy as np
import pytest

from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.planning.links import PAIR_CODE, draw_radios, find_links
from gbp_gtsam.scenarios.runs import ScenarioRunner, build_team, run_scenario
from gbp_gtsam.scenarios.simulation.motion import advance_horizons, at_goal, plan_increment
from gbp_gtsam.scenarios.simulation.simulator import Simulator


def _brute_pairs(pos, r):
    n = len(pos)
    return {(i, j) for i in range(n) for j in range(n)
            if i != j and np.linalg.norm(pos[i] - pos[j]) <= r}


def test_find_links_are_the_ordered_pairs_in_range_with_twins():
    rng = np.random.default_rng(3)
    pos = rng.uniform(0, 20, (30, 2))
    rid = rng.permutation(100)[:30].astype(np.int64)
    links = find_links(pos, rid, 5.0, np.ones(30, bool))
    got = set(zip(links.a.tolist(), links.b.tolist(), strict=True))
    assert got == _brute_pairs(pos, 5.0)
    assert np.all(np.diff(links.code) > 0)  # sorted by (rid_a, rid_b)
    assert np.array_equal(links.code, rid[links.a] * PAIR_CODE + rid[links.b])
    assert np.array_equal(links.a[links.twin], links.b)
    assert np.array_equal(links.b[links.twin], links.a)
    assert links.up.all()


def test_find_links_handshake_keeps_existing_pairs_and_needs_both_radios_for_new_ones():
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    rid = np.array([0, 1, 2], dtype=np.int64)
    radio = np.array([True, False, True])
    everyone = find_links(pos, rid, 1.5, radio)  # no handshake: all four ordered pairs
    assert everyone.a.size == 4 and not everyone.up.any()
    existing = np.array([0 * PAIR_CODE + 1, 1 * PAIR_CODE + 0], dtype=np.int64)
    kept = find_links(pos, rid, 1.5, radio, existing)
    assert kept.code.tolist() == existing.tolist()  # the new pair 1-2 waits for radio 1
    assert not kept.up.any()
    assert find_links(pos[:1], rid[:1], 1.5, radio[:1]).a.size == 0


def test_draw_radios_rates_and_exact_counts():
    rng = np.random.default_rng(0)
    assert draw_radios(rng, 5, 0.0, "bernoulli").all()
    on = np.concatenate([draw_radios(rng, 1000, 0.3, "bernoulli") for _ in range(20)])
    assert abs((~on).mean() - 0.3) < 0.01
    for _ in range(10):
        assert (~draw_radios(rng, 11, 0.3, "exact")).sum() == round(0.3 * 11)


def test_plan_increment_interpolates_the_plan_at_dt():
    times = np.array([0.0, 0.5, 1.5, 3.0])
    means = np.zeros((1, 4, 4))
    means[0, :, 0] = [0.0, 1.0, 2.0, 5.0]
    # dt inside the first gap: (dt / t1)(mu1 - mu0); later: linear between the variables
    assert plan_increment(means, times, 0.25, "interpolate")[0, 0] == pytest.approx(0.5)
    assert plan_increment(means, times, 1.0, "interpolate")[0, 0] == pytest.approx(1.5)
    assert plan_increment(means, times, 1.0, "first_step")[0, 0] == pytest.approx(2.0)


def test_advance_horizons_moves_at_the_speed_rule_and_waits_on_the_leash():
    hor = np.array([[0.0, 0.0], [0.0, 0.0]])
    target = np.array([[10.0, 0.0], [0.05, 0.0]])
    state = np.zeros((2, 4))
    kw = dict(v_target=2.0, dt=0.1, horizon_s=3.0)
    out = advance_horizons(hor, target, state, horizon_speed="arrive", leash=0.0, **kw)
    assert out[0].tolist() == pytest.approx([0.2, 0.0, 2.0, 0.0])
    assert out[1].tolist() == pytest.approx([0.05, 0.0, 0.5, 0.0])  # d / dt: reaches it
    ref = advance_horizons(hor, target, state, horizon_speed="first_order", leash=0.0, **kw)
    assert ref[1, 2] == pytest.approx(0.05)  # min(v, d)
    far = np.array([[7.0, 0.0], [1.0, 0.0]])  # 7 m ahead > leash 1 x 2 m/s x 3 s
    held = advance_horizons(far, target, state, horizon_speed="arrive", leash=1.0, **kw)
    assert held[0, :2].tolist() == [7.0, 0.0] and held[1, 0] != 1.0


def test_at_goal_uses_the_tolerance_per_robot():
    state = np.array([[0.0, 0.0, 0, 0], [3.0, 0.0, 0, 0]])
    goal = np.array([[0.5, 0.0], [0.0, 0.0]])
    assert at_goal(state, goal, np.array([1.0, 1.0])).tolist() == [True, False]
    assert at_goal(state, goal, 4.0).tolist() == [True, True]


def test_build_world_uses_the_given_simulator_factory_and_refuses_it_for_orca():
    sc = load_scenario("circle").replace(robots__count=4, duration=1.0)
    made = []

    class Counting(Simulator):
        def solve_timestep(self, links):
            made.append(self.step_index)
            return super().solve_timestep(links)

    def factory(config, field=None, bounds=None):
        return Counting(config, field, bounds=bounds)

    config, field, world = build_team(sc, factory)
    assert isinstance(world, Counting) and field is None
    m = run_scenario(sc, None, progress=False, simulator=factory)
    assert made == list(range(m.steps)) and m.steps == 10
    made.clear()
    ours = ScenarioRunner(sc, simulator=factory).run()
    plain = ScenarioRunner(sc).run()
    assert len(made) == 10
    np.testing.assert_array_equal(ours.positions, plain.positions)
    with pytest.raises(ValueError, match="orca"):
        ScenarioRunner(sc.replace(mode="orca"), simulator=factory)


def test_a_worlds_result_metrics_are_in_the_one_write_of_the_results(tmp_path):
    """What a simulator adds to the metrics (a runtime's block, a failure) is merged before
    the summary line and the single write of metrics.json and the completion marker."""
    import json

    class Reporting(Simulator):
        def result_metrics(self):
            return {"outcome": "failed", "error": "robot 3 fell silent",
                    "runtime": {"flagged": True, "flags": ["worker_restarted"]}}

    sc = load_scenario("circle").replace(robots__count=3, duration=1.0)
    m = run_scenario(sc, tmp_path, progress=False,
                     simulator=lambda config, field=None, bounds=None: Reporting(
                         config, field, bounds=bounds))
    written = json.loads((tmp_path / "metrics.json").read_text())
    marker = json.loads((tmp_path / "run_complete.json").read_text())
    assert written["outcome"] == m.outcome == marker["outcome"] == "failed"
    assert written["error"] == "robot 3 fell silent"
    assert written["runtime"]["flags"] == ["worker_restarted"]
    assert written["summary"].endswith("FLAGGED by the runtime: worker_restarted")
    assert marker["summary"] == written["summary"]
    plain = run_scenario(sc, None, progress=False)
    assert plain.outcome == "completed" and plain.runtime is None
