import json

import numpy as np
import pytest

from gbp_gtsam.cli import main
from gbp_gtsam.scenarios.circle import count_collisions


def test_cli_writes_four_files(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "circle", "--robots", "3", "--seed", "1", "--out", str(out),
                 "--steps", "4", "--no-progress"]) == 0
    for name in ("metrics.json", "trajectories.csv", "trajectories.png", "run.gif"):
        assert (out / name).stat().st_size > 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["seed"] == 1 and m["steps"] == 4 and "gtsam" in m["versions"]
    rows = np.loadtxt(out / "trajectories.csv", delimiter=",", skiprows=1)
    assert rows.shape == (3 * 5, 6)


def test_cli_bad_gamma(tmp_path):
    with pytest.raises(SystemExit):
        main(["run", "circle", "--gamma", "2", "--out", str(tmp_path)])


def test_collisions_rising_edge():
    # two robots (r=1) overlap at t=1 and t=2, apart at t=3, overlap again at t=4
    xs = {0: 5.0, 1: 1.5, 2: 1.0, 3: 3.0, 4: 1.0}
    traj = np.array([[t, i, (xs[t] if i else 0.0), 0, 0, 0] for t in xs for i in (0, 1)])
    assert count_collisions(traj, {0: 1.0, 1: 1.0}) == 2
