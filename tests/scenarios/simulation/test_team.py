"""``Team``: what every team simulator shares; ``World`` is its old name (deprecated)."""

from __future__ import annotations

import pytest

from gbp_gtsam.scenarios.simulation import Simulator, Team
from gbp_gtsam.scenarios.simulation.orca import OrcaSimulator


def test_the_simulators_are_teams():
    assert issubclass(Simulator, Team) and issubclass(OrcaSimulator, Team)


@pytest.mark.parametrize(
    "module",
    ["gbp_gtsam.scenarios.simulation.team", "gbp_gtsam.scenarios.simulation",
     "gbp_gtsam.scenarios.world"],
)
def test_the_old_name_world_warns_and_is_team(module):
    import importlib

    mod = importlib.import_module(module)
    with pytest.warns(DeprecationWarning, match="Team"):
        assert mod.World is Team
