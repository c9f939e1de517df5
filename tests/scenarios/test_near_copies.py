"""NearCopies (the external passes' candidate test) gives the copies a test of every
copy gives: its bounding-box prefilter drops only pairs with no copy within reach."""

import numpy as np

from gbp_gtsam.scenarios.team_engine import NearCopies


def _every_copy(N, K, la, lb, reach2, down, seen, mean):
    """The test copy by copy (the definition)."""
    m = K - 1
    X = mean[0].reshape(N, K)[:, 1:]
    Y = mean[1].reshape(N, K)[:, 1:]
    bx, by = X[lb].copy(), Y[lb].copy()
    sx = seen.reshape(la.size, m, 4)
    bx[down], by[down] = sx[down, :, 0], sx[down, :, 1]
    d2 = (X[la] - bx) ** 2 + (Y[la] - by) ** 2
    return np.flatnonzero(d2 < reach2.reshape(la.size, m))


def test_box_prefilter_keeps_every_copy_within_reach():
    rng = np.random.default_rng(3)
    for trial in range(20):
        N, K = 60, 11
        m = K - 1
        # horizons: a start and steps of random length, some robots bunched together
        start = rng.uniform(-30, 30, (N, 1, 2)) * (0.2 if trial % 2 else 1.0)
        steps = rng.normal(scale=rng.uniform(0.1, 2.0), size=(N, K, 2)).cumsum(axis=1)
        xy = start + steps
        mean = np.zeros((4, N * K))
        mean[0], mean[1] = xy[..., 0].ravel(), xy[..., 1].ravel()
        a, b = np.triu_indices(N, 1)
        la, lb = np.concatenate([a, b]), np.concatenate([b, a])
        P = la.size
        reach2 = np.repeat(rng.choice([2.2**2, 4.0**2, -1.0], P, p=[0.6, 0.3, 0.1]), m)
        down = rng.random(P) < 0.2
        seen = rng.uniform(-30, 30, (P * m, 4))
        mean[0, :5] = np.nan  # a diverged robot is never near
        near = NearCopies(N, K, la, lb, reach2, down, seen)
        got = near.within(mean)
        want = _every_copy(N, K, la, lb, reach2, down, seen, mean)
        np.testing.assert_array_equal(got, want)
        assert want.size > 0


def test_touching_boxes_at_the_reach():
    """A copy exactly at the reach is not within it; the box test keeps the boundary."""
    N, K = 2, 3
    mean = np.zeros((4, N * K))
    mean[0] = [0.0, 0.0, 0.0, 0.0, 3.0, 2.0]  # robot 1's variable 2 at 2.0 m from 0
    la, lb = np.array([0, 1]), np.array([1, 0])
    reach2 = np.full(4, 4.0)
    near = NearCopies(N, K, la, lb, reach2, np.zeros(2, bool), np.zeros((4, 4)))
    np.testing.assert_array_equal(near.within(mean), [])
    near = NearCopies(N, K, la, lb, np.full(4, 4.0 + 1e-12), np.zeros(2, bool), np.zeros((4, 4)))
    np.testing.assert_array_equal(near.within(mean), [1, 3])
