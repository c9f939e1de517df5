"""Mode, planner, solver and preset choices are declared once (the run keys' metadata and
``PRESETS``); the CLI offers exactly those."""

from __future__ import annotations

import re

import pytest

from gbp_gtsam.cli import main
from gbp_gtsam.scenarios.config.params import RunSpec
from gbp_gtsam.scenarios.config.presets import PRESETS


def _offered(option, capsys):
    """The choices ``gbp-gtsam run`` lists when ``option`` gets a value it does not know."""
    with pytest.raises(SystemExit):
        main(["run", "junction", option, "no-such-choice"])
    err = capsys.readouterr().err
    listed = re.search(r"invalid choice: 'no-such-choice' \(choose from (.*)\)", err).group(1)
    return [c.strip().strip("'") for c in listed.split(",")]


@pytest.mark.parametrize("key", ["mode", "planner", "solver"])
def test_the_cli_offers_the_declared_choices(key, capsys):
    declared = RunSpec.__dataclass_fields__[key].metadata["choices"]
    assert _offered(f"--{key}", capsys) == list(declared)


def test_the_cli_offers_the_declared_presets(capsys):
    assert _offered("--preset", capsys) == list(PRESETS)
