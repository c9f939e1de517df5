"""The straight-line planner."""

from __future__ import annotations

import numpy as np
import pytest

from gbp_gtsam.scenarios.world import StraightLine

from .common import CIRCLE


def test_straight_line():
    path = StraightLine().plan(np.array([1.0, 2.0]), np.array([3.0, 4.0]), CIRCLE, None, 1.0)
    np.testing.assert_array_equal(path, [[1, 2], [3, 4]])


def test_straight_line_checks_its_points():
    with pytest.raises(ValueError, match="goal must be a finite point"):
        StraightLine().plan(np.zeros(2), np.array([np.nan, 0.0]), CIRCLE, None, 1.0)
