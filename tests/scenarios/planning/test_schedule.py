import numpy as np
import pytest

from gbp_gtsam.solvers.schedule import SCHEDULES, schedule


def idx(m):
    return np.flatnonzero(m).tolist()


def test_equal_counts_every_iteration_both():
    for name in SCHEDULES:
        i, e = schedule(name, 10, 10)
        assert i.all() and e.all()


def test_interleave_evenly():
    i, e = schedule("interleave-evenly", 10, 5)
    assert i.all() and idx(e) == [0, 2, 4, 6, 8]


def test_soon_late():
    _, e = schedule("soon-as-possible", 10, 3)
    assert idx(e) == [0, 1, 2]
    _, e = schedule("late-as-possible", 10, 3)
    assert idx(e) == [7, 8, 9]


def test_centred_and_half():
    _, e = schedule("centred", 10, 4)
    assert idx(e) == [3, 4, 5, 6]
    _, e = schedule("half-beginning-half-end", 10, 4)
    assert idx(e) == [0, 1, 8, 9]
    i, _ = schedule("half-beginning-half-end", 5, 10)
    assert idx(i) == [0, 1, 2, 8, 9]


def test_counts_preserved():
    for name in SCHEDULES:
        for ti, te in [(50, 10), (3, 7), (0, 4)]:
            i, e = schedule(name, ti, te)
            assert i.sum() == ti and e.sum() == te and len(i) == max(ti, te)


def test_unknown_name_lists_valid():
    with pytest.raises(ValueError, match="interleave-evenly"):
        schedule("random", 1, 1)
