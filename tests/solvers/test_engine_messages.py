"""The engine's message and mean editing API (what a planner uses to carry messages from one
engine to the next): read back what was set, refuse wrong shapes, and a carried-over state
continues exactly as the engine it came from."""

import numpy as np
import pytest

from gbp_gtsam.factors import DynamicsFactor, PoseFactor
from gbp_gtsam.solvers.engine import EngineOptions, GBPEngine
from gbp_gtsam.solvers.graph import FactorGroup, Variables


def _chain(K=5, seed=0):
    rng = np.random.default_rng(seed)
    V = K
    start = rng.normal(size=(V, 4))
    groups = [
        FactorGroup("pose", (4,), np.array([[0], [K - 1]]), kind=PoseFactor(sigma=0.1),
                    params={"target": rng.normal(size=(2, 4))}),
        FactorGroup("dynamics", (4, 4), np.stack([np.arange(K - 1), np.arange(1, K)], -1),
                    kind=DynamicsFactor(sigma=0.5), params={"dt": np.full(K - 1, 0.3)}),
    ]
    variables = Variables(np.arange(V, dtype=np.int64), np.full(V, 4), np.ones(V, bool), start)
    return GBPEngine(variables, groups, EngineOptions(relinearize="always"))


def test_messages_round_trip_and_shape_checks():
    eng = _chain()
    for _ in range(3):
        eng.iterate()
    m = eng.messages("dynamics", 1)
    assert m.shape == (14, 4)  # T + d = 10 + 4 rows, one column per factor
    x = np.random.default_rng(1).normal(size=(14, 2))
    eng.set_messages("dynamics", 1, [0, 2], x)
    np.testing.assert_array_equal(eng.messages("dynamics", 1, [0, 2]), x)
    np.testing.assert_array_equal(eng.messages("dynamics", 1, [1, 3]), m[:, [1, 3]])
    with pytest.raises(ValueError, match="dynamics slot 1: messages of shape"):
        eng.set_messages("dynamics", 1, [0], np.zeros((13, 1)))


def test_carried_messages_and_means_continue_exactly():
    a = _chain(seed=3)
    for _ in range(2):
        a.iterate()
    b = _chain(seed=3)
    for g, gs in enumerate(a.groups):
        for s in range(len(gs.g.dims)):
            b.set_messages(g, s, np.arange(gs.g.size), a.messages(g, s))
    b.set_means(np.arange(5), a.classes[0].mean.T)
    b.refresh_beliefs(means=False)
    for _ in range(3):
        a.iterate()
        b.iterate()
    np.testing.assert_allclose(b.classes[0].mean, a.classes[0].mean, rtol=0, atol=1e-12)


def test_set_means_checks_shape():
    eng = _chain()
    eng.set_means([1, 3], np.ones((2, 4)))
    assert np.array_equal(eng.mean_of(3), np.ones(4))
    with pytest.raises(ValueError, match="means of shape"):
        eng.set_means([1], np.ones((2, 4)))


def test_rows_outside_a_group_are_refused_not_written_into_its_neighbour():
    eng = _chain()
    for _ in range(2):
        eng.iterate()
    before = eng.messages("dynamics", 0)  # the pose group's columns come right before
    pose = eng.messages("pose", 0)
    x = np.ones((14, 1))
    with pytest.raises(IndexError, match=r"group pose: rows must be in \[0, 2\)"):
        eng.set_messages("pose", 0, [2], x)  # row 2 of pose would be dynamics' column
    with pytest.raises(IndexError, match="rows must be in"):
        eng.set_incoming("dynamics", 1, [-1], x)
    with pytest.raises(IndexError, match="rows must be in"):
        eng.messages("pose", 0, [5])
    with pytest.raises(IndexError, match="slot 2 out of range"):
        eng.incoming("dynamics", 2)
    np.testing.assert_array_equal(eng.messages("dynamics", 0), before)  # nothing written
    np.testing.assert_array_equal(eng.messages("pose", 0), pose)


def test_set_means_refuses_ids_outside_the_graph():
    eng = _chain()
    with pytest.raises(IndexError, match=r"variable ids must be in \[0, 5\)"):
        eng.set_means([-1], np.ones((1, 4)))  # would wrap to the last variable
    with pytest.raises(IndexError, match="variable ids"):
        eng.set_means([5], np.ones((1, 4)))
