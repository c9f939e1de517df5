"""A tiny scenario for run tests: two robots 5 m from their goals (``NEAR``), as a file
(:func:`near_scenario`) and run through the CLI (:func:`run_near`)."""

from __future__ import annotations

from pathlib import Path

from gbp_gtsam.cli import main

#: Two robots 5 m from their goals at 2 m/s: both arrive at about 3 s.
NEAR = """\
name = "near"
seed = 0
duration = {duration}
mode = "local"
planner = "straight"

[map]
bounds = [-20.0, 20.0, -20.0, 20.0]
{extra_map}

[robots]
layout = "explicit"
count = 2
starts = [[0.0, 0.0], [0.0, 10.0]]
goals = [[5.0, 0.0], [{goal_x}, 10.0]]
radius = 1.0
v_target = 2.0
despawn = true

[planning]
horizon = 3.0
"""


def near_scenario(
    tmp_path: Path, duration: float = 6.0, goal_x: float = 5.0, extra_map: str = ""
) -> str:
    path = tmp_path / "near.toml"
    path.write_text(
        NEAR.format(duration=duration, goal_x=goal_x, extra_map=extra_map), encoding="utf-8"
    )
    return str(path)


def run_near(tmp_path: Path, out: Path, *extra: str, **near) -> int:
    return main(
        ["run", near_scenario(tmp_path, **near), "--out", str(out), "--no-progress", *extra]
    )
