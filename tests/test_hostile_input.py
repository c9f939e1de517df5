"""Hostile input, the smaller cases (issue 25): a line break inside ``--set``, booleans and
numeric strings as coordinates, ``--mode orca`` with an LM solver or gap, ``steps=0``.
Each is refused (exit 2 from the CLI, a ValueError from the API) before anything is made.
"""

from __future__ import annotations

import numpy as np
import pytest

from gbp_gtsam.cli import main
from gbp_gtsam.scenarios.config.overrides import set_overrides
from gbp_gtsam.scenarios.config.scenario import ScenarioError, load_scenario
from gbp_gtsam.scenarios.runs import run_scenario


def _refused(capsys, tmp_path, *args: str) -> str:
    out = tmp_path / "out"
    code = main(["run", *args, "--steps", "1", "--out", str(out), "--no-progress", "--no-gif"])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert err.startswith("gbp-gtsam: error: ") and "Traceback" not in err, err
    assert not out.exists()
    return err


@pytest.mark.parametrize("item", ["planning.dt=0.1\nduration = 5", "duration=5\r\nmode='pt'",
                                  "robots.count=2\x00"])
def test_a_line_break_in_a_set_value_is_refused_not_half_read(tmp_path, capsys, item):
    """(TOML read ``duration = 5`` after the newline as another key of the one value's
    table, and the key was silently dropped.)"""
    err = _refused(capsys, tmp_path, "circle", "--set", item)
    assert "a line break (or NUL)" in err and item.split("=")[0] in err
    with pytest.raises(ScenarioError, match="line break"):
        set_overrides([item])


def test_a_value_nested_too_deep_in_set_is_named(tmp_path, capsys):
    err = _refused(capsys, tmp_path, "circle", "--set", "duration=" + "[" * 5000)
    assert "--set duration: its value is nested too deep" in err


@pytest.mark.parametrize(
    ("key", "value", "index"),
    [
        ("robots.starts", "[[true, 0.0]]", "robots.starts[0] = [True, 0.0]"),
        ("robots.goals", '[["30", 0.0]]', "robots.goals[0] = ['30', 0.0]"),
        ("robots.starts", "[[0.0, false]]", "robots.starts[0] = [0.0, False]"),
    ],
)
def test_booleans_and_numeric_strings_are_no_coordinates(tmp_path, capsys, key, value, index):
    """(``np.asarray(..., float)`` turned true into 1.0 and "30" into 30.0.)"""
    base = ["--set", "robots.layout=explicit", "--set", "robots.count=1", "--set", "mode=wt",
            "--set", "robots.starts=[[0.0, 0.0]]", "--set", "robots.goals=[[30.0, 0.0]]"]
    err = _refused(capsys, tmp_path, "circle", *base, "--set", f"{key}={value}")
    assert index in err and "expected a point [x, y] of two numbers" in err
    s = load_scenario("circle")  # the control: numbers are accepted (ints too)
    ok = s.replace(robots__layout="explicit", robots__count=1, mode="wt",
                   robots__starts=[[0, 0]], robots__goals=[[30, np.float64(0.0)]])
    assert ok.robots.starts == ((0.0, 0.0),) and ok.robots.goals == ((30.0, 0.0),)


def test_orca_with_an_lm_solver_or_a_gap_is_refused_not_ignored(tmp_path, capsys):
    """(The ORCA baseline ignored both while metrics.json said solver "lm".)"""
    err = _refused(capsys, tmp_path, "circle", "--mode", "orca", "--solver", "lm")
    assert "solver = 'lm': mode = 'orca'" in err
    err = _refused(capsys, tmp_path, "circle", "--mode", "orca", "--record-gap")
    assert "record_gap = true: mode = 'orca'" in err
    with pytest.raises(ScenarioError, match="solver = 'lm'"):
        load_scenario("circle").replace(mode="orca", solver="lm")
    load_scenario("circle").replace(mode="orca")  # the control: the baseline itself runs


@pytest.mark.parametrize("steps", [0, -1, True, 1.5, "3"])
def test_run_scenario_refuses_steps_that_run_nothing(tmp_path, steps):
    """(``steps=0`` reported outcome "completed" with nothing run.)"""
    out = tmp_path / "out"
    s = load_scenario("circle").replace(robots__count=2)
    with pytest.raises(ValueError, match=r"steps = .*: expected an integer >= 1"):
        run_scenario(s, out, steps=steps, progress=False)
    assert not out.exists()


def test_a_numpy_integer_steps_runs_that_many(tmp_path):
    s = load_scenario("circle").replace(robots__count=2)
    r = run_scenario(s, None, steps=np.int64(2), progress=False)
    assert r.steps == 2 and r.outcome == "completed"
