"""A user's factor kind in the planner (``planning.factors``), for every placement.

For each placement a kind from outside the package (``tests/support/user_kinds.py`` and the
worked example's ``examples/planner_factor/my_factors.py``) is added to a junction run; then

* the centralised joint graph holds one instance per placement variable (``PLACEMENTS``'
  definition, written out here) with the kind's own params, found by
  :func:`gbp_gtsam.factors.kind_of` (independent of how the planner lays its groups out);
* the batched distributed planner, frozen at that state and damped, reaches the joint LM
  optimum of the graph with the factor in it (and that optimum moved: the factor acts);
* the per-robot runtime runs the unary and step factors exactly as the batched planner does,
  and refuses robot-pair factors naming them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from support.user_kinds import Spacing, StepSmoothing

from gbp_gtsam.factors import kind_of
from gbp_gtsam.scenarios.config.factors import PlanningFactor
from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.planning.joint import variable_key
from gbp_gtsam.scenarios.runs.runner import ScenarioRunner, run_scenario
from gbp_gtsam.scenarios.studies.frozen import run_frozen

EXAMPLE = Path(__file__).resolve().parents[3] / "examples" / "planner_factor"
sys.path.insert(0, str(EXAMPLE))
from my_factors import SpeedLimitFactor  # noqa: E402

STEPS = 40  # timesteps before the frozen state: 6 robots, several within radio range


def _factor(on):
    if on == "steps":
        return PlanningFactor(StepSmoothing(sigma=0.5), on="steps")
    if on == "pairs":
        return PlanningFactor(Spacing(sigma=20.0), on="pairs", params={"d": 6.0})
    return PlanningFactor(SpeedLimitFactor(sigma=0.2), on=on, params={"v_max": 3.0})


def _scenario(*factors):
    sc = load_scenario("junction").replace(robots__count=8, duration=20.0,
                                           tracking__tracking_jacobian="exact")
    return sc.replace(planning__factors=factors) if factors else sc


def _state(scenario):
    runner = ScenarioRunner(scenario)
    runner.start()
    for _ in range(STEPS):
        runner.step()
    return runner.sim


def _expected_keys(sim, on):
    """The variables an instance of each placement connects, from PLACEMENTS' wording."""
    K = sim.K
    rids = [r.rid for r in sim.robots]
    if on == "pairs":
        pos = {r.rid: r.state[:2] for r in sim.robots}
        near = [(a, b) for i, a in enumerate(rids) for b in rids[i + 1:]
                if np.linalg.norm(pos[a] - pos[b]) <= sim.cfg.planning.r_comms]
        assert near, "the state must have linked robots"
        return sorted(tuple(sorted((variable_key(a, k, K), variable_key(b, k, K))))
                      for a, b in near for k in range(1, K))
    ks = {"all": range(K), "interior": range(1, K - 1), "last": [K - 1],
          "steps": range(K - 1)}[on]
    if on == "steps":
        return sorted((variable_key(r, k, K), variable_key(r, k + 1, K))
                      for r in rids for k in ks)
    return sorted((variable_key(r, k, K),) for r in rids for k in ks)


@pytest.fixture(scope="module")
def plain_state():
    return _state(_scenario())


@pytest.mark.parametrize("on", ["all", "interior", "last", "steps", "pairs"])
def test_the_joint_graph_holds_the_users_factor_where_it_is_placed(on):
    factor = _factor(on)
    sim = _state(_scenario(factor))
    graph, _ = sim.joint_graph([r.mean for r in sim.robots])
    found, params = [], []
    for i in range(graph.size()):
        got = kind_of(graph.at(i))
        if got is not None and got[0] == factor.kind:
            found.append(tuple(sorted(graph.at(i).keys())))
            params.append(got[1])
    assert sorted(found) == _expected_keys(sim, on)
    for p in params:
        assert {k: float(v) for k, v in p.items()} == dict(factor.params)


@pytest.mark.parametrize("on", ["interior", "last", "steps", "pairs"])
def test_the_batched_planner_reaches_the_joint_optimum_with_the_users_factor(on, plain_state):
    sim = _state(_scenario(_factor(on)))
    run = run_frozen(sim, 300, damping=0.5)
    assert run.final_gap < 1e-8 and run.velocity_gap[-1] < 1e-7
    if on != "last":  # (x_{K-1} is pinned by its anchor: a factor there cannot move it)
        # the factor acts: the same state's optimum without it is elsewhere
        plain = run_frozen(plain_state, 1, damping=0.5).optimum
        assert np.abs(run.optimum - plain).max() > 1e-3


def test_a_unary_factor_changes_the_run_and_shows_in_its_config(tmp_path):
    cap = PlanningFactor(SpeedLimitFactor(sigma=0.05), on="interior", params={"v_max": 3.0})
    quiet = {"progress": False}
    free = run_scenario(_scenario(), **quiet)
    capped = run_scenario(_scenario(cap), tmp_path, **quiet)
    assert capped.max_speed < free.max_speed - 1.0
    assert capped.config["planning"]["factors"] == [cap.to_dict()]
    assert "factors" not in free.config["planning"]  # (default runs' metrics unchanged)
    written = (tmp_path / "metrics.json").read_text("utf-8")
    assert '"kind": "my_factors:SpeedLimitFactor"' in written


@pytest.mark.parametrize(("on", "steps"), [("interior", 12), ("steps", 16)])
def test_the_per_robot_runtime_runs_own_factors_as_the_batched_planner(on, steps):
    """To 1e-9, over as many timesteps as the batched planner's own sensitivity allows: with
    the cap active, a 1e-11 m change of one start grows in the batched planner itself to
    8e-10 m by timestep 9 and 2e-8 m by 16; the per-robot gap was 3e-10 m at 12 and 7e-9 m
    at 16 (measured 2026-12-24, the cap at sigma = 0.2 m/s, v_max = 3 m/s)."""
    from gbp_gtsam.runtime.local import PerRobotSimulator

    sc = _scenario(_factor(on))
    a, b = ScenarioRunner(sc), ScenarioRunner(sc)
    b.sim = PerRobotSimulator(b.config, b.field, bounds=tuple(sc.map.bounds))
    b.sim.set_exits(sc.map.exit_lines())  # the junction's exit rule, as build_team gives a's
    a.start(), b.start()
    for _ in range(steps):
        a.step(), b.step()
        ra, rb = a.sim.robots, b.sim.robots
        assert [r.rid for r in ra] == [r.rid for r in rb]
        gap = max((np.abs(x.mean - y.mean).max() for x, y in zip(ra, rb, strict=True)),
                  default=0.0)
        assert gap < 1e-9
    assert len(a.sim.robots) >= 3


def test_the_per_robot_runtime_refuses_pair_factors_by_name():
    from gbp_gtsam.runtime.local import PerRobotSimulator

    sc = _scenario(_factor("pairs"))
    r = ScenarioRunner(sc)
    with pytest.raises(ValueError, match=r"planning\.factors: 'spacing' \(on = 'pairs'\)"):
        PerRobotSimulator(r.config, r.field, bounds=tuple(sc.map.bounds))


def test_the_joint_lm_solver_in_the_loop_uses_the_users_factor():
    """solver = 'lm' (the centralised reference in the loop) plans with the cap too."""
    cap = PlanningFactor(SpeedLimitFactor(sigma=0.05), on="interior", params={"v_max": 3.0})
    quiet = {"progress": False, "steps": 35}  # (free 5.7, capped 3.9 m/s at 35 timesteps)
    free = run_scenario(_scenario(), solver="lm", **quiet)
    capped = run_scenario(_scenario(cap), solver="lm", **quiet)
    assert capped.max_speed < free.max_speed - 1.0
