"""The ``[rrtstar]`` scenario section: RRT*'s magics-like options (first solution, sparse edge
checks) and a planning margin, from the scenario to the planner and its clearance (the
options themselves: tests/scenarios/world/planners/test_rrt_star.py)."""

from __future__ import annotations

import pytest

from gbp_gtsam.scenarios.config.scenario import ScenarioError, load_scenario


def test_the_scenario_section_reaches_the_planner_and_its_clearance():
    sc = load_scenario("complex").replace(
        planner="rrtstar", robots__radius=2.0, robots__count=4, duration=8.0,
        rrtstar__margin=1.0, rrtstar__step=5.0, rrtstar__first_solution=True,
    )
    assert sc.planning_clearance() == 3.0
    assert sc.to_dict()["rrtstar"]["margin"] == 1.0
    from gbp_gtsam.scenarios.runs import ScenarioRunner

    runner = ScenarioRunner(sc, None, None)
    assert (runner.planner.step, runner.planner.first_solution) == (5.0, True)
    runner.run(5, None, False)
    assert runner.paths
    for path in runner.paths.values():
        # every edge keeps the radius plus the margin (the exact check, default spacing)
        assert sc.map.segment_clear(path[:-1], path[1:], 3.0 - 1e-9).all()
    assert load_scenario("junction").replace(rrtstar__margin=1.0).planning_clearance() == 1.0


@pytest.mark.parametrize(
    "key, value, match",
    [
        ("rrtstar__check_spacing", 0.0, "rrtstar.check_spacing = 0"),
        ("rrtstar__margin", -1.0, "rrtstar.margin = -1"),
        ("rrtstar__iterations", 0, "rrtstar.iterations = 0"),
        ("rrtstar__budget", 5, "rrtstar.budget"),
    ],
)
def test_bad_rrtstar_values_are_named(key, value, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario("complex").replace(**{key: value})
