"""One interface for a timestep's solve (``simulation/solvers.py``): the names ``run.solver``
accepts, the default chosen from the configuration, and a solver of one's own."""

from __future__ import annotations

import numpy as np

from gbp_gtsam.scenarios.config.params import RunSpec
from gbp_gtsam.scenarios.config.scenario import load_scenario
from gbp_gtsam.scenarios.runs.runner import ScenarioRunner
from gbp_gtsam.scenarios.simulation import SOLVERS, BatchedGBP, JointLM, Simulator


def _run(scenario, steps=25, solver=None):
    runner = ScenarioRunner(scenario)
    if solver is not None:  # the same world, solved by ``solver``
        runner.sim = Simulator(runner.config, runner.field, bounds=tuple(scenario.map.bounds),
                               solver=solver)
        runner.sim.set_exits(scenario.map.exit_lines())  # as build_team gives its own
    runner.start()
    for _ in range(steps):
        runner.step()
    return runner


def test_every_run_solver_name_has_a_timestep_solver():
    assert list(SOLVERS) == list(RunSpec.__dataclass_fields__["solver"].metadata["choices"])


def test_the_configuration_picks_the_solver():
    sc = load_scenario("junction").replace(robots__count=4)
    assert isinstance(_run(sc, 1).sim.solver, BatchedGBP)
    assert isinstance(_run(sc.replace(solver="lm"), 1).sim.solver, JointLM)


def test_a_solver_passed_in_is_the_one_used():
    """A solver of one's own (here: the batched one, counting its calls) gives the same run
    as the default, and is called once per timestep with robots."""

    class Counting(BatchedGBP):
        calls = 0

        def solve(self, team, links):
            type(self).calls += 1
            return super().solve(team, links)

    sc = load_scenario("junction").replace(robots__count=6)
    mine, default = _run(sc, solver=Counting()), _run(sc)
    assert Counting.calls == 25
    a, b = mine.record(), default.record()
    assert np.array_equal(a.positions, b.positions, equal_nan=True)


def test_joint_lm_in_the_loop_is_the_optimum_of_each_timestep():
    """JointLM's means are a minimum of the joint graph: LM started there does not move."""
    from gbp_gtsam.scenarios.planning.joint import solve_joint

    runner = _run(load_scenario("junction").replace(robots__count=6, solver="lm"), 20)
    sim = runner.sim
    links = sim.current_links()
    means = JointLM().solve(sim, links)
    graph, values = sim.joint_graph(means)
    again = sim.means_from_values(solve_joint(graph, values))
    assert np.abs(again - means).max() < 1e-6
