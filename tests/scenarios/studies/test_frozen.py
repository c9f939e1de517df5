"""GBP at frozen planner states reaches the joint optimum of the same graph, when damped.

States from runs of the circle, the junction and the complex map, with robots in contact
(or, in the complex map, next to walls). Undamped, the planner's GBP settles on the junction
state but not on the others: its hinge factors (inter-robot beyond d_safe, obstacle beyond
d_o) switch fully on and off at their activation boundary, a limit cycle. Damping every
message (a silenced factor's message decays) settles it at the optimum.
"""

from __future__ import annotations

import numpy as np
import pytest

from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs import ScenarioRunner
from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig, Simulator
from gbp_gtsam.scenarios.studies.frozen import frozen_copy, run_frozen
from gbp_gtsam.testing import assert_planner_reaches_joint_optimum


def _circle():
    sim = Simulator(PlannerConfig.gbpplanner_circle())
    for i in range(4):
        a = 2 * np.pi * i / 4 + 0.1
        sim.spawn([6 * np.cos(a), 6 * np.sin(a)], [-6 * np.cos(a), -6 * np.sin(a)])
    for _ in range(15):
        sim.step()
    return sim


def _state(name, steps, **kw):
    runner = ScenarioRunner(load_scenario(name).replace(**kw), tracking_jacobian="exact")
    runner.start()
    for _ in range(steps):
        runner.step()
    return runner.sim


@pytest.fixture(scope="module")
def states():
    return {
        "circle": _circle(),
        "junction": _state("junction", 120, mode="pt", robots__count=12),
        "complex": _state("complex", 150, mode="pt", planner="sp", robots__count=10),
    }


@pytest.mark.parametrize("name", ["circle", "junction", "complex"])
def test_damped_gbp_reaches_the_joint_optimum(states, name):
    run = assert_planner_reaches_joint_optimum(states[name], iterations=200, tol=1e-8)
    assert run.velocity_gap[-1] < 1e-6


def test_undamped_gbp_cycles_at_the_circle_state(states):
    """The finding the damping answers: undamped, the gap does not shrink with iterations
    (four robots meeting: their inter-robot factors switch on and off every iteration)."""
    run = run_frozen(states["circle"], 200)
    assert run.position_gap[-50:].min() > 0.1


def test_the_helper_names_the_gap_when_gbp_does_not_get_there(states):
    with pytest.raises(AssertionError, match="from the joint optimum after 50 iterations"):
        assert_planner_reaches_joint_optimum(states["circle"], iterations=50, tol=1e-12,
                                             damping=0.0)


def test_frozen_copy_leaves_the_simulator_alone_and_refuses_built_in_settings(states):
    sim = states["circle"]
    before = [r.mean.copy() for r in sim.robots]
    run_frozen(sim, 5, damping=0.5)
    assert all(np.array_equal(a, r.mean) for a, r in zip(before, sim.robots, strict=True))
    with pytest.raises(ValueError, match="sigma_dynamics"):
        frozen_copy(sim, sigma_dynamics=0.2)
