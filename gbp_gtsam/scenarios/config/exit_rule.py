"""The combination check of ``robots.arrive_rule = "exit_line"``: the map has exit
cross-sections (:meth:`~gbp_gtsam.scenarios.world.Map.exit_lines`) and every goal of the
layout lies on one (:func:`check_exit_rule`, part of
:meth:`~gbp_gtsam.scenarios.config.scenario.Scenario.check`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gbp_gtsam.scenarios.config.errors import ScenarioError

if TYPE_CHECKING:
    from gbp_gtsam.scenarios.config.scenario import Scenario


def check_exit_rule(scenario: Scenario) -> None:
    """``robots.arrive_rule = "exit_line"``: the map has exit cross-sections and every goal
    of the layout lies on one; the rule reads the robot's own state, not a planned variable.

    Raises:
        ScenarioError: naming the key (``robots.arrive_rule``, ``robots.arrive_variable``,
            ``robots.goals`` or the layout) and the goal off every exit.
    """
    r = scenario.robots
    if r.arrive_rule != "exit_line":
        return
    exits = scenario.map.exit_lines()
    if not len(exits):
        raise ScenarioError(
            "robots.arrive_rule = 'exit_line': the map has no exit cross-sections (border "
            "entries: corridors running into the grid's edge); expected arrive_rule = "
            "'goal' on this map"
        )
    if r.arrive_variable:
        raise ScenarioError(
            f"robots.arrive_variable = {r.arrive_variable}: applies to robots.arrive_rule = "
            "'goal' only; expected 0 with arrive_rule = 'exit_line' (the robot's own "
            "crossing of its exit's line)"
        )
    goals = scenario.spawn_candidates()[1]
    off = np.flatnonzero(exits.of_goals(goals) < 0)
    if off.size:
        p = goals[off[0]]
        key = "robots.goals" if r.layout == "explicit" else f"robots.layout = {r.layout!r}"
        raise ScenarioError(
            f"robots.arrive_rule = 'exit_line': {key}: goal ({p[0]:.2f}, {p[1]:.2f}) m lies "
            "on no exit's cross-section (the line across an exit corridor through its exit "
            "point); expected goals at the map's exits (layout 'junction') or arrive_rule = "
            "'goal'"
        )
