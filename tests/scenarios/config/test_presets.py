"""The reference presets switch the loop's named choices, and the loop honours each one."""

from __future__ import annotations

import numpy as np
import pytest

from gbp_gtsam.scenarios.config.presets import PRESETS, apply_preset, preset_changes
from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import ScenarioRunner, planner_config
from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig, Simulator
from gbp_gtsam.solvers.engine import GBPEngine


@pytest.mark.parametrize("name", list(PRESETS))
def test_presets_reach_the_planner_config(name):
    sc = apply_preset(load_scenario("circle"), name)
    cfg = planner_config(sc)
    for key, value in PRESETS[name].items():
        assert cfg.value(key) == value, key


def test_unknown_preset_names_the_known_ones():
    with pytest.raises(ValueError, match="paper, magics, gbpplanner"):
        preset_changes("nope")


def _updates_per_pass(sim, steps=3):
    """Per engine iteration, which groups were asked to update (label -> any row)."""
    seen = []
    orig = GBPEngine.iterate

    def spy(self, update=None, **k):
        labels = {gs.g.label for gi, gs in enumerate(self.groups)
                  if update is None or gi not in update or np.any(update[gi])}
        seen.append(labels)
        return orig(self, update=update, **k)

    GBPEngine.iterate = spy
    try:
        for _ in range(steps):
            sim.step()
    finally:
        GBPEngine.iterate = orig
    return seen


def _crossing(**cfg):
    sim = Simulator(PlannerConfig.gbpplanner_circle(horizon=4.0, **cfg))
    sim.spawn([-3, 0.0], [3, 0.0])
    sim.spawn([3, 0.1], [-3, 0.1])
    return sim


def test_external_passes_update_every_factor_in_gbpplanners_loop():
    ours = _updates_per_pass(_crossing())
    theirs = _updates_per_pass(_crossing(external_updates="all"))
    ext_ours = [s for s in ours if "inter_robot" in s]
    ext_theirs = [s for s in theirs if "inter_robot" in s]
    assert ext_ours and all("dynamics" not in s for s in ext_ours)
    assert ext_theirs and all("dynamics" in s for s in ext_theirs)


def test_a_frozen_down_link_keeps_its_messages():
    """γ = 1 after contact: with down_link = "freeze" the copies do not update at all;
    with "recompute" they recompute from the stale view."""
    out = {}
    for mode in ("freeze", "recompute"):
        sim = _crossing(down_link=mode, r_comms=10.0)
        for _ in range(12):
            sim.step()
        gi = sim.engine.groups[-1]
        sim.cfg = PlannerConfig(**{**sim.cfg.__dict__, "comms_failure": 1.0})
        before = sim.engine.classes[0].msg[:, gi.off[0] + np.arange(gi.g.size)].copy()
        sim.step()
        gi = sim.engine.groups[-1]
        after = sim.engine.classes[0].msg[:, gi.off[0] + np.arange(gi.g.size)]
        out[mode] = np.abs(after - before).max()
    assert out["freeze"] == 0.0
    assert out["recompute"] > 0.0


def test_exact_comms_failure_switches_off_round_gamma_n_radios():
    sim = Simulator(
        PlannerConfig.gbpplanner_circle(comms_failure=0.3, comms_failure_model="exact", seed=1)
    )
    counts = [int((~sim.radios(10)).sum()) for _ in range(50)]
    assert set(counts) == {3}
    bern = Simulator(PlannerConfig.gbpplanner_circle(comms_failure=0.3, seed=1))
    assert len({int((~bern.radios(10)).sum()) for _ in range(50)}) > 1


def test_start_at_rest_and_horizon_speed():
    rest = Simulator(PlannerConfig.gbpplanner_circle())
    rest.spawn([0, 0.0], [20, 0.0])
    moving = Simulator(PlannerConfig.gbpplanner_circle(start_at_rest=False))
    moving.spawn([0, 0.0], [20, 0.0])
    assert np.allclose(rest.robots[0].state[2:], 0.0)
    assert np.allclose(moving.robots[0].state[2:], [2.0, 0.0])
    # near its goal the references' horizon slows as min(v, distance); "arrive" does not
    for mode, expect in (("exponential", 0.5), ("arrive", 2.0)):
        sim = Simulator(PlannerConfig.gbpplanner_circle(horizon_speed=mode))
        sim.spawn([0, 0.0], [20, 0.0])
        r = sim.robots[0]
        r.horizon = np.array([19.5, 0.0, 2.0, 0.0])
        sim.step()
        assert np.hypot(*sim.robots[0].horizon[2:]) == pytest.approx(expect, rel=0.05)


def test_tracking_delay_keeps_a_new_robots_tracking_off():
    sc = load_scenario("junction_solo").replace(mode="pt")
    for delay in (0, 25):
        run = ScenarioRunner(sc, tracking_delay=delay)
        run.spawn_due()
        passes = _updates_per_pass(run.sim, steps=3)
        internal = [s for s in passes if "inter_robot" not in s]
        with_tracking = sum("tracking" in s for s in internal)
        # 10 internal passes per timestep; a delay of 25 keeps the first 25 without it
        assert with_tracking == (30 if delay == 0 else 5)
