import numpy as np
import pytest

from gbp_gtsam.scenarios.planning.batched import TeamEngine
from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig, Simulator

from .reference_robots import ReferenceSimulator


def crowd(cls, **kw):
    cfg = PlannerConfig.gbpplanner_circle(
        horizon=4.0, internal_iterations=4, external_iterations=4, r_comms=12.0, **kw
    )
    sim = cls(cfg)
    sim.spawn([-6, 0.0], [6, 0.2])
    sim.spawn([6, 0.3], [-6, 0.0])
    sim.spawn([0.2, -6], [0.0, 6])
    return sim


@pytest.mark.parametrize("gamma,schedule", [(0.0, "interleave-evenly"), (0.4, "centred")])
def test_batched_equals_per_robot_reference(gamma, schedule):
    kw = dict(comms_failure=gamma, schedule=schedule, seed=3)
    if schedule == "centred":
        kw.update()
    a, b = crowd(Simulator, **kw), crowd(ReferenceSimulator, **kw)
    for n in range(12):
        a.step()
        b.step()
        if n == 6:
            a.spawn([-6, 6], [6, -6])
            b.spawn([-6, 6], [6, -6])
        for ra, rb in zip(a.robots, b.robots, strict=True):
            assert np.abs(ra.mean - rb.mean).max() < 1e-9
            assert np.abs(ra.state - rb.state).max() < 1e-9
    assert a.inter_robot_copies > 0  # the robots did interact


@pytest.mark.parametrize("gamma", [0.0, 0.4])
def test_rebuilt_inter_robot_group_equals_reference(monkeypatch, gamma):
    """The other way of keeping the engine across timesteps (the inter-robot group
    rebuilt and its copies' messages carried over, taken when the slot table runs out
    or is compacted) gives the reference's numbers too."""
    kw = dict(comms_failure=gamma, schedule="interleave-evenly", seed=5)
    a, b = crowd(Simulator, **kw), crowd(ReferenceSimulator, **kw)
    monkeypatch.setattr(TeamEngine, "_refit", lambda self, eng, links, means: None)
    for _ in range(10):
        a.step()
        b.step()
        for ra, rb in zip(a.robots, b.robots, strict=True):
            assert np.abs(ra.mean - rb.mean).max() < 1e-9
    assert a.inter_robot_copies > 0
