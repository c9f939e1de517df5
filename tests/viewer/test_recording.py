"""The simulator records, per timestep, its inter-robot links and radios (for viewers)."""

import numpy as np
import pytest
from support.circle import circle_simulator

from gbp_gtsam.scenarios.simulation.recording import link_snapshot
from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig


def _run(gamma: float, steps: int = 50, handshake: bool = False):
    cfg = PlannerConfig.gbpplanner_circle(
        radius=1.0, v_target=2.0, horizon=5.0, r_comms=15.0, comms_failure=gamma, seed=3,
        link_handshake=handshake,
    )
    sim = circle_simulator(6, cfg, radius=12.0)
    sim.run(steps)
    traj = np.asarray(sim.trajectory).reshape(-1, 6)
    times = np.unique(traj[:, 0])
    pos = np.full((len(times), 6, 2), np.nan)
    pos[np.searchsorted(times, traj[:, 0]), traj[:, 1].astype(int)] = traj[:, 2:4]
    return sim, times, pos


def _near(p: np.ndarray, r: float) -> set[tuple[int, int]]:
    """All pairs within r (brute force, independent of the simulator's KD-tree)."""
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    i, j = np.nonzero(np.triu(d <= r, 1))
    return set(zip(i.tolist(), j.tolist(), strict=True))


def test_links_follow_every_horizon_entry_and_start_empty():
    sim, times, _ = _run(0.0, 10)
    assert len(sim.links) == len(sim.horizons)
    assert [t for t, _ in sim.links] == [h[0] for h in sim.horizons]
    first = sim.links[0][1]
    assert first.pairs.shape == (0, 2) and first.radio_off.size == 0


def test_links_without_failures_are_the_pairs_within_r_comms_at_plan_time():
    sim, times, pos = _run(0.0)
    grew = False
    for i in range(1, len(sim.links)):
        snap = sim.links[i][1]
        # the plan of the step that ended at times[i] saw the positions of times[i - 1]
        expected = _near(pos[i - 1], sim.cfg.planning.r_comms)
        assert set(map(tuple, snap.pairs.tolist())) == expected, i
        assert snap.up.all() and snap.radio_off.size == 0
        assert np.all(snap.pairs[:, 0] < snap.pairs[:, 1])
        grew |= 0 < len(expected) < 15
    assert grew  # the test saw some but not all pairs linked


@pytest.mark.parametrize("handshake", [True, False])
def test_links_with_failures_keep_existing_factors_and_need_a_handshake(handshake):
    """With a handshake a new link needs both radios on (existing ones persist); without
    one (the references) every pair in range is linked, up when both radios are on."""
    sim, times, pos = _run(0.5, handshake=handshake)
    prev: set = set()
    offs = []
    for i in range(1, len(sim.links)):
        snap = sim.links[i][1]
        off = set(snap.radio_off.tolist())
        offs.append(len(off))
        pairs = [tuple(p) for p in snap.pairs.tolist()]
        near = _near(pos[i - 1], sim.cfg.planning.r_comms)
        both_on = {p for p in near if p[0] not in off and p[1] not in off}
        assert set(pairs) == (near & (prev | both_on) if handshake else near), i
        up = [a not in off and b not in off for a, b in pairs]
        np.testing.assert_array_equal(snap.up, up)
        prev = set(pairs)
    assert 0.35 < np.mean(offs) / 6 < 0.65  # radios off with probability gamma = 0.5


def test_snapshot_maps_slots_to_robot_ids():
    rid = np.array([7, 3, 9])
    a = np.array([0, 1, 0, 2])
    b = np.array([1, 0, 2, 0])
    radio = np.array([True, True, False])
    s = link_snapshot(rid, a, b, radio[a] & radio[b], radio)
    np.testing.assert_array_equal(s.pairs, [[3, 7], [7, 9]])
    np.testing.assert_array_equal(s.up, [True, False])
    np.testing.assert_array_equal(s.radio_off, [9])


@pytest.mark.parametrize("n", [0, 1])
def test_snapshot_of_no_links(n):
    s = link_snapshot(np.arange(n), np.zeros(0, int), np.zeros(0, int), np.zeros(0, bool),
                      np.ones(n, bool))
    assert s.pairs.shape == (0, 2)
