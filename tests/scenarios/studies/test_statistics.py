"""The reports' statistics: mean and sample std, the 95 % half-width over runs, seeds."""

from __future__ import annotations

import math

import pytest

from gbp_gtsam.scenarios.studies import mean_std, over_runs, seed_list


def test_mean_and_sample_std_leave_out_missing_values():
    assert mean_std([1.0, 2.0, 3.0]) == pytest.approx((2.0, 1.0))  # ddof 1
    assert mean_std([1.0, math.nan, None, 3.0]) == pytest.approx((2.0, math.sqrt(2)))
    mean, sd = mean_std([4.0])
    assert mean == 4.0 and math.isnan(sd)
    assert all(math.isnan(x) for x in mean_std([]))


def test_the_half_width_over_runs_is_students_t():
    mean, sd, half = over_runs([0.5, 0.6, 0.7])
    assert (mean, sd) == pytest.approx((0.6, 0.1))
    assert half == pytest.approx(4.30265273 * 0.1 / math.sqrt(3))  # t(0.975, 2) s / sqrt(n)
    assert math.isnan(over_runs([1.0, math.nan])[2])  # one run: no interval


def test_seeds_start_with_the_papers_and_fill_up_without_repeats():
    assert seed_list(3) == [0, 1, 2]
    assert seed_list(4, (0, 31, 2)) == [0, 31, 2, 1]
    assert seed_list(2, (0, 31, 227)) == [0, 31]
