"""The scenarios package's surface: the entry points at the top, old import paths working
for one minor version with a DeprecationWarning."""

from __future__ import annotations

import importlib
import warnings

import pytest

import gbp_gtsam.scenarios as scenarios


def test_the_entry_points_are_on_the_package_surface():
    from gbp_gtsam.scenarios import (  # noqa: F401
        HorizonModel,
        PlannerConfig,
        PlanningFactor,
        Scenario,
        ScenarioRunner,
        load_scenario,
        run_scenario,
    )

    for name in scenarios.__all__:
        assert hasattr(scenarios, name), name
    sc = load_scenario("junction").replace(robots__count=2, duration=1.0)
    assert isinstance(sc, Scenario)
    report = run_scenario(sc, progress=False)
    assert report.robots == 2


@pytest.mark.parametrize(
    ("old", "name", "new"),
    [
        ("gbp_gtsam.scenarios.run", "run_scenario", "gbp_gtsam.app"),
        ("gbp_gtsam.scenarios.run", "ScenarioRunner", "gbp_gtsam.scenarios.runs"),
        ("gbp_gtsam.experiments", "EXPERIMENTS", "gbp_gtsam.scenarios.studies"),
        ("gbp_gtsam.scenarios.maps", "Map", "gbp_gtsam.scenarios.world"),
    ],
)
def test_old_paths_work_and_warn(old, name, new):
    module = importlib.import_module(old)
    with pytest.warns(DeprecationWarning, match=new.replace(".", r"\.")):
        got = getattr(module, name)
    assert got is getattr(importlib.import_module(new), name)


def test_the_config_package_keeps_load_scenario_without_a_warning():
    """``gbp_gtsam.scenarios.config`` was a module and is now the stage package: the same
    name still holds ``load_scenario`` (a current path, so no warning)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        from gbp_gtsam.scenarios.config import load_scenario

    assert load_scenario is scenarios.load_scenario
