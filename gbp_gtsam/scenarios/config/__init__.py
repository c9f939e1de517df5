"""Scenario configuration: the validated parameter sections, the :class:`Scenario` read from
TOML, the reference planners' presets and the shipped scenario files (``data/*.toml``)."""

from gbp_gtsam.scenarios.config.errors import ScenarioError
from gbp_gtsam.scenarios.config.params import (
    SECTIONS,
    MapSpec,
    PlanningSpec,
    RobotsSpec,
    RRTStarSpec,
    RunSpec,
    TrackingSpec,
    parameter_table,
    section_of,
)
from gbp_gtsam.scenarios.config.presets import apply_preset, preset_changes
from gbp_gtsam.scenarios.config.scenario import (
    Scenario,
    ScenarioWarning,
    load_scenario,
    shipped_scenarios,
)

__all__ = [
    "SECTIONS",
    "MapSpec",
    "PlanningSpec",
    "RRTStarSpec",
    "RobotsSpec",
    "RunSpec",
    "Scenario",
    "ScenarioError",
    "ScenarioWarning",
    "TrackingSpec",
    "apply_preset",
    "load_scenario",
    "parameter_table",
    "preset_changes",
    "section_of",
    "shipped_scenarios",
]
