import json

import numpy as np
import pytest

from gbp_gtsam.cli import EXIT_NOT_ARRIVED, main
from gbp_gtsam.scenarios.runs.metrics import inter_robot_collisions


def test_cli_writes_four_files(tmp_path):
    out = tmp_path / "run"
    assert (
        main(
            [
                "run",
                "circle",
                "--robots",
                "3",
                "--seed",
                "1",
                "--out",
                str(out),
                "--steps",
                "4",
                "--no-progress",
            ]
        )
        == EXIT_NOT_ARRIVED  # 4 steps: no robot arrives
    )
    for name in ("metrics.json", "trajectories.csv", "trajectories.png", "run.gif"):
        assert (out / name).stat().st_size > 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["seed"] == 1 and m["steps"] == 4 and "gtsam" in m["versions"]
    rows = np.loadtxt(out / "trajectories.csv", delimiter=",", skiprows=1)
    assert rows.shape == (3 * 5, 6)


def test_cli_bad_gamma(tmp_path, capsys):
    assert main(["run", "circle", "--gamma", "2", "--out", str(tmp_path)]) == 2
    assert "comms_failure = 2.0" in capsys.readouterr().err


def test_cli_unknown_option_value_exits():
    with pytest.raises(SystemExit):
        main(["run", "circle", "--mode", "sideways"])


def test_collisions_rising_edge():
    # two robots (r=1) overlap at t=1 and t=2, apart at t=3, overlap again at t=4
    xs = {0: 5.0, 1: 1.5, 2: 1.0, 3: 3.0, 4: 1.0}
    pos = np.array([[[0.0, 0.0], [xs[t], 0.0]] for t in sorted(xs)])
    count, events = inter_robot_collisions(pos, np.array([1.0, 1.0]), np.array(sorted(xs), float))
    assert count == 2
    assert [e[0] for e in events] == [1.0, 4.0]
