import numpy as np
import pytest

from gbp_gtsam.scenarios.planning.robots import (
    horizon_steps,
    horizon_timesteps,
    interpolate,
    step_dts,
)


def test_steps_h25():
    assert horizon_steps(25).tolist() == [0, 1, 2, 3, 5, 7, 9, 12, 15, 18, 22, 25]


def test_gbpplanner_circle_steps():
    t0, steps = horizon_timesteps(1.0, 2.0, 10.0)
    assert t0 == 0.25
    assert steps.tolist() == [0, 1, 2, 3, 5, 7, 9, 12, 15, 18, 22, 26, 30, 35, 40]
    assert np.allclose(step_dts(t0, steps)[:4], [0.25, 0.25, 0.25, 0.5])


def test_bad_horizon():
    with pytest.raises(ValueError, match="H must be"):
        horizon_steps(0)


def test_interpolate_endpoints():
    steps = horizon_steps(25)
    m = interpolate(np.zeros(4), np.array([25.0, 0, 1, 0]), steps)
    assert m.shape == (12, 4)
    assert np.allclose(m[:, 0], steps)
