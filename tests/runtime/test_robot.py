"""The per-robot planner (each robot its own graph, messages exchanged explicitly)
against the batched engine of the in-process Simulator, run side by side."""

import numpy as np
import pytest
from runtime_helpers import lockstep, max_mean_gap, runner

from gbp_gtsam.gaussian import chol_solve
from gbp_gtsam.runtime.local import PerRobotSimulator
from gbp_gtsam.runtime.robot import solve
from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig, Simulator


def test_circle_8_robots_equals_batched_engine():
    """Up to the timestep where the symmetric circle breaks its symmetry: from there a
    1e-11 perturbation of the batched engine's own start grows to metres
    (test_circle_gap_is_the_batched_engines_own_sensitivity)."""
    a, b = runner("circle", 8), runner("circle", 8, PerRobotSimulator)
    gaps = []
    lockstep([a, b], 10, lambda rs, i: gaps.append(max_mean_gap(*rs)))
    assert max(gaps) < 1e-9
    assert a.sim.inter_robot_copies > 0


@pytest.mark.slow
def test_circle_gap_is_the_batched_engines_own_sensitivity():
    """The batched engine against itself with one start moved by 1e-11 m: the gap grows
    past 1e-3 by timestep 32; the per-robot planner's gap to it stays < 1e-9 up to 28."""
    a, b = runner("circle", 8), runner("circle", 8)
    c = runner("circle", 8, PerRobotSimulator)
    for r in (a, b, c):
        r.spawn_due()
    b.sim.robots[0].state = b.sim.robots[0].state + 1e-11
    self_gap, ours = [], []
    for _ in range(32):
        for r in (a, b, c):
            r.sim.step()
        self_gap.append(max_mean_gap(a, b))
        ours.append(max_mean_gap(a, c))
    assert max(ours[:28]) < 1e-9
    assert self_gap[-1] > 1e-3


def test_junction_equals_batched_engine():
    """Mode pt: tracking factors (segments, delay), obstacles, spawns at 2/s, despawns.

    With the exact tracking Jacobian. The paper's (eq. 5) points along ``x - x_meas`` with
    norm ``d_a``: undefined where a horizon state lies on its path, as every robot does when
    it spawns on the two-way junction's inbound lane, so there the direction is picked by
    rounding noise and the two implementations' 1e-12 differences grow to ~1e-7 in one
    timestep (measured 2026-12-18; on the dead-ends junction, where spawns are off the path
    line, both Jacobians agree to 1e-11)."""
    a = runner("junction", 8, tracking_jacobian="exact")
    b = runner("junction", 8, PerRobotSimulator, tracking_jacobian="exact")
    gaps = []
    lockstep([a, b], 16, lambda rs, i: gaps.append(max_mean_gap(*rs)))
    assert max(gaps) < 1e-9
    assert len(a.sim.robots) >= 4  # (they meet later: the slow test below)
    for ra, rb in zip(a.sim.robots, b.sim.robots, strict=True):
        assert np.array_equal(ra.segments, rb.segments)
        assert ra.iterations == rb.iterations


@pytest.mark.slow
def test_junction_12_robots_long_equals_batched_engine():
    a = runner("junction", 12, tracking_jacobian="exact")
    b = runner("junction", 12, PerRobotSimulator, tracking_jacobian="exact")
    gaps, present = [], []

    def check(rs, i):
        gaps.append(max_mean_gap(*rs))
        present.append(len(rs[0].sim.robots))

    lockstep([a, b], 90, check)
    assert max(gaps) < 1e-9
    assert max(present) >= 8 and a.sim.inter_robot_copies > 0


def crowd(cls, **kw):
    cfg = PlannerConfig.gbpplanner_circle(
        horizon=4.0, internal_iterations=4, external_iterations=4, r_comms=12.0, seed=3, **kw
    )
    sim = cls(cfg)
    sim.spawn([-6, 0.0], [6, 0.2])
    sim.spawn([6, 0.3], [-6, 0.0])
    sim.spawn([0.2, -6], [0.0, 6])
    return sim


@pytest.mark.parametrize(
    "kw",
    [
        dict(comms_failure=0.4),
        dict(comms_failure=0.4, down_link="freeze", schedule="centred"),
        dict(comms_failure=0.3, external_updates="all", link_handshake=True),
        dict(comms_failure=0.3, comms_failure_model="exact", warm_start=False),
    ],
)
def test_down_links_and_loop_variants_equal_batched_engine(kw):
    """Radios off (stale incoming messages and views), frozen down links, gbpplanner's
    external passes, handshakes, spawns mid-run."""
    a, b = crowd(Simulator, **kw), crowd(PerRobotSimulator, **kw)
    downs = 0
    for n in range(14):
        a.step()
        b.step()
        downs += int((~a.radio).sum())
        if n == 5:
            a.spawn([-6, 6], [6, -6])
            b.spawn([-6, 6], [6, -6])
        for ra, rb in zip(a.robots, b.robots, strict=True):
            assert np.abs(ra.mean - rb.mean).max() < 1e-9
    assert downs > 0 and a.inter_robot_copies > 0


def test_damping_is_refused_with_a_clear_error():
    with pytest.raises(ValueError, match="damping=0.5"):
        PerRobotSimulator(PlannerConfig.gbpplanner_circle(damping=0.5))


def test_fast_solve_matches_chol_solve_on_singular_and_regular_matrices():
    rng = np.random.default_rng(1)
    A = np.stack([(lambda m: m @ m.T)(rng.normal(size=(4, 4))) for _ in range(6)])
    A[2] = np.diag([1e30, 1.0, 0.0, 2.0])  # a held direction
    v = rng.normal(size=4)
    A[4] = np.outer(v, v)  # rank 1
    Y = rng.normal(size=(6, 4, 3))
    for mode, rank_tol in (("hold", 1e-9), ("marginalise", 0.0)):
        X, bad = solve(A, Y, mode, rank_tol)
        X2, bad2 = chol_solve(
            A.transpose(1, 2, 0), Y.transpose(1, 2, 0), singular=mode, rank_tol=rank_tol
        )
        assert np.array_equal(bad, bad2)
        assert np.allclose(X, X2.transpose(2, 0, 1), rtol=1e-10, atol=1e-12)
