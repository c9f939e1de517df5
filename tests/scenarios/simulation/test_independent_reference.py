"""The distributed planner against a reference written from its rules alone.

``independent_planner.py`` shares no code with ``gbp_gtsam`` (see its docstring for every
rule it implements). First its own pieces are checked against closed forms, then the
:class:`~gbp_gtsam.scenarios.simulation.simulator.Simulator` is run beside it on a crossing team
with
links coming and going, robots spawning mid-run and radios off, comparing every robot's
state, horizon state and horizon means at every timestep.

Agreement, measured (2026-12-15, 120 steps, seed 4; five seeds in the slow variants):
within 1.6e-10 everywhere (that one step of the γ = 0 run; ~4e-12 elsewhere), and within
5e-12 once the reference also applies the engine's cancellation-noise floor: the 1.6e-10
is the engine dropping message entries below 1e-12 of a factor's block, amplified at a
sensitive step, not a rule of the planner.

Why not at the paper's factor strengths over these runs: there undamped GBP amplifies
rounding. In the first timestep of ``PlannerConfig.gbpplanner_circle()`` (six robots in
contact) the reference differs from its own *rounding twin* (the same messages solved by
LU instead of a pseudo-inverse) by 1.7e-12 after one iteration and 5.7e-5 m after ten, and
the planner differs from the reference by as much (ratio 1.0-1.5 at every iteration count,
:func:`test_default_configuration_parts_only_as_rounding_does`): correct implementations
that round differently part at ~10x per iteration, and over a run by metres. The long
runs therefore use weaker inter-robot factors and a 4 s horizon (``σ_i = 0.3``,
``T = 4 s``), where rounding differences stay ~1e-12, and the paper's strengths with one
external iteration per timestep, bounded by the reference's rounding spread.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gbp_gtsam.scenarios.config.timesteps import horizon_timesteps
from gbp_gtsam.scenarios.simulation.simulator import PlannerConfig, Simulator
from gbp_gtsam.solvers.schedule import schedule

from . import independent_planner as ref_mod
from .independent_planner import IndependentPlanner, RefConfig

#: the agreement asserted where rounding differences do not grow (measured: ~5e-12)
TOL = 1e-9
#: comms range (m); not the 7 m between neighbours on the start circle (rounding decides)
R_COMMS = 6.8


# -- the reference's own pieces -------------------------------------------------------------
def test_reference_defaults_are_the_planners():
    """RefConfig's defaults are PlannerConfig's (so a changed default shows up here), and
    the reference's horizon grid and schedule are the planner's."""
    pc = PlannerConfig.gbpplanner_circle()
    for f in dataclasses.fields(RefConfig):
        assert pc.value(f.name) == f.default, f.name
    for radius, v, T in ((1.0, 2.0, 10.0), (1.0, 2.0, 4.0), (2.0, 1.5, 7.3), (0.3, 2.0, 0.2)):
        t0, steps = ref_mod.horizon_grid(radius, v, T)
        t0p, stepsp = horizon_timesteps(radius, v, T)
        assert t0 == t0p
        np.testing.assert_array_equal(steps, stepsp)
    for T_I, T_E in ((10, 10), (10, 4), (3, 7), (10, 1), (1, 1), (6, 5)):
        mine = ref_mod.interleave_evenly(T_I, T_E)
        theirs = schedule("interleave-evenly", T_I, T_E)
        for a, b in zip(mine, theirs, strict=True):
            np.testing.assert_array_equal(a, b)


def test_horizon_grid_by_hand():
    t0, steps = ref_mod.horizon_grid(1.0, 2.0, 10.0)
    assert t0 == 0.25
    assert steps.tolist() == [0, 1, 2, 3, 5, 7, 9, 12, 15, 18, 22, 26, 30, 35, 40]
    assert ref_mod.horizon_grid(1.0, 2.0, 4.0)[1].tolist() == [0, 1, 2, 3, 5, 7, 9, 12, 15, 16]
    # T / t0 = 3 - 1e-12: floor(T/t0 + 1e-9) = 3, not 2
    assert ref_mod.horizon_grid(1.0, 2.0, 0.75 - 2.5e-13)[1].tolist() == [0, 1, 2, 3]


def test_dynamics_potential_is_the_closed_form_wna_precision():
    dts = np.array([0.25, 0.5, 1.25])
    sigma = 0.1
    P = ref_mod.dynamics_potential(dts, sigma)
    for b, dt in enumerate(dts):
        blk = np.array([[12 / dt**3, -6 / dt**2], [-6 / dt**2, 4 / dt]]) / sigma**2
        W = np.kron(blk, np.eye(2))  # rows x, y, vx, vy
        A = np.eye(4)
        A[0, 2] = A[1, 3] = dt
        J = np.hstack([A, -np.eye(4)])
        np.testing.assert_allclose(P[b], J.T @ W @ J, rtol=1e-10, atol=1e-8)
        # constant-velocity motion costs nothing
        x0 = np.array([1.0, -2.0, 0.5, 0.3])
        x1 = A @ x0
        assert np.abs(P[b] @ np.concatenate([x0, x1])).max() < 1e-9 * np.abs(P[b]).max()


def _hermite(p0, v0, p1, v1, T, t):
    """Cubic Hermite interpolant and its derivative at times ``t`` ``(n,)``."""
    s = (t / T)[:, None]
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    d00, d10 = (6 * s**2 - 6 * s) / T, 3 * s**2 - 4 * s + 1
    d01, d11 = (-6 * s**2 + 6 * s) / T, 3 * s**2 - 2 * s
    pos = h00 * p0 + h10 * T * v0 + h01 * p1 + h11 * T * v1
    vel = d00 * p0 + d10 * v0 + d01 * p1 + d11 * v1
    return pos, vel


def test_warm_start_is_the_anchored_chain():
    """A new robot's means are the cubic Hermite curve between its anchored states (the
    white-noise-acceleration prior's posterior mean) and its beliefs are the chain's exact
    marginals (a dense conditional solve)."""
    ref = IndependentPlanner(RefConfig(horizon=4.0))
    ref.spawn([1.0, -2.0], [6.0, 1.0])
    rob = ref.robots[0]
    rob.state = np.array([1.0, -2.0, 0.7, -0.4])  # not at rest: a general chain
    ref.warm_start(rob)
    K, times = ref.K, ref.t0 * ref.steps
    pos, vel = _hermite(
        rob.state[:2], rob.state[2:], rob.horizon[:2], rob.horizon[2:], times[-1], times
    )
    np.testing.assert_allclose(rob.mean[:, :2], pos, atol=1e-9)
    np.testing.assert_allclose(rob.mean[:, 2:], vel, atol=1e-9)
    # dense: the dynamics factors' joint precision, the two ends fixed
    L = np.zeros((4 * K, 4 * K))
    for k, P in enumerate(ref.P_dyn):
        L[4 * k : 4 * k + 8, 4 * k : 4 * k + 8] += P
    mid = np.arange(4, 4 * (K - 1))
    end = np.r_[0:4, 4 * (K - 1) : 4 * K]
    x_end = np.concatenate([rob.state, rob.horizon])
    cov = np.linalg.inv(L[np.ix_(mid, mid)])
    mu = -cov @ L[np.ix_(mid, end)] @ x_end
    np.testing.assert_allclose(rob.mean[1:-1].ravel(), mu, atol=1e-9)
    lam, _ = ref.chain_beliefs([rob])
    for k in range(1, K - 1):
        blk = cov[4 * (k - 1) : 4 * k, 4 * (k - 1) : 4 * k]
        np.testing.assert_allclose(np.linalg.inv(lam[0, k]), blk, rtol=1e-8, atol=1e-14)
    # the planner with no iterations at all plans exactly its warm start
    sim = Simulator(
        PlannerConfig.gbpplanner_circle(horizon=4.0, internal_iterations=0, external_iterations=0)
    )
    sim.spawn([1.0, -2.0], [6.0, 1.0])
    sim.robots[0].state = rob.state.copy()
    sim.plan()
    np.testing.assert_allclose(sim.robots[0].mean, rob.mean, atol=1e-9)


def _inter_robot_setup(d_safe=2.2, sigma=0.01):
    xa = np.array([[0.3, 0.1, 1.0, 0.2]])
    xb = np.array([[1.5, 0.9, -0.5, 0.4]])
    active, P, q = ref_mod.inter_robot_potential(xa, xb, np.array([d_safe]), sigma)
    return xa, xb, active, P, q


def test_inter_robot_factor_jacobian_is_the_derivative():
    d_safe = 2.2
    xa, xb, active, P, q = _inter_robot_setup()
    assert active[0]

    def h(x):
        return 1.0 - np.linalg.norm(x[:2] - x[4:6]) / d_safe

    x0 = np.concatenate([xa[0], xb[0]])
    J = np.array([(h(x0 + e) - h(x0 - e)) / 2e-6 for e in 1e-6 * np.eye(8)])
    lam = 1.0 / 0.01**2
    np.testing.assert_allclose(P[0], lam * np.outer(J, J), rtol=1e-6, atol=1e-3)
    np.testing.assert_allclose(q[0], lam * J * (J @ x0 - h(x0)), rtol=1e-6, atol=1e-3)
    far = ref_mod.inter_robot_potential(xa, xb + [[5.0, 0, 0, 0]], np.array([d_safe]), 0.01)
    assert not far[0][0] and not far[1].any() and not far[2].any()


def test_inter_robot_message_is_the_scalar_marginal():
    """The Schur message equals integrating the scalar residual over the other end:
    ``r ~ N(h0 + j_a (x_a − a0) + j_b (μ_b − b0), σ² + j_b Σ_b j_bᵀ)``."""
    rng = np.random.default_rng(7)
    sigma = 0.01
    xa, xb, _, P, q = _inter_robot_setup(sigma=sigma)
    x0 = np.concatenate([xa[0], xb[0]])
    d_safe = 2.2
    rho = np.linalg.norm(x0[:2] - x0[4:6])
    g = (x0[:2] - x0[4:6]) / (d_safe * rho)
    j = np.r_[-g, 0, 0, g, 0, 0]
    h0 = 1.0 - rho / d_safe
    for s in (0, 1):
        S, R = slice(4 * s, 4 * s + 4), slice(4 - 4 * s, 8 - 4 * s)
        A = rng.normal(size=(4, 4))
        C = A @ A.T + 0.5 * np.eye(4)  # incoming on the other end
        mu = rng.normal(size=4)
        lam, eta = ref_mod.message(P, q, s, C[None], (C @ mu)[None])
        var = sigma**2 + j[R] @ np.linalg.solve(C, j[R])
        lam_cf = np.outer(j[S], j[S]) / var
        eta_cf = j[S] * (j[S] @ x0[S] - h0 - j[R] @ (mu - x0[R])) / var
        np.testing.assert_allclose(lam[0], lam_cf, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(eta[0], eta_cf, rtol=1e-9, atol=1e-9)


def test_singular_incoming_is_integrated_out():
    """With no information on the other end the factor sends nothing; with information
    on some directions only, the pseudo-inverse message is the limit of adding a vanishing
    prior ``εI`` on the free ones (what the engine's floored pivots compute)."""
    _, _, _, P, q = _inter_robot_setup()
    lam, eta = ref_mod.message(P, q, 0, np.zeros((1, 4, 4)), np.zeros((1, 4)))
    scale = np.abs(P).max()
    assert np.abs(lam).max() < 1e-12 * scale and np.abs(eta).max() < 1e-12 * np.abs(q).max()
    # information on the velocities and on one position direction only
    C = np.diag([0.0, 3.0, 5.0, 7.0])
    c = C @ np.array([0.2, -0.4, 1.0, 0.5])
    for s in (0, 1):
        lam, eta = ref_mod.message(P, q, s, C[None], c[None])
        prev = None
        for eps in (1e-4, 1e-6, 1e-8):
            Ce = C + eps * np.eye(4)
            Ssl, Rsl = slice(4 * s, 4 * s + 4), slice(4 - 4 * s, 8 - 4 * s)
            M = P[0][Rsl, Rsl] + Ce
            X = np.linalg.solve(M, np.column_stack([P[0][Rsl, Ssl], q[0][Rsl] + c]))
            lam_e = P[0][Ssl, Ssl] - P[0][Ssl, Rsl] @ X[:, :4]
            gap = np.abs(lam_e - lam[0]).max() / scale
            if prev is not None:
                assert gap < prev  # converging to the pseudo-inverse message
            prev = gap
        assert prev < 1e-6
    # dynamics: the potential's own block is full rank, so any incoming is fine
    Pd = ref_mod.dynamics_potential(np.array([0.5]), 0.1)
    lam, _ = ref_mod.message(Pd, np.zeros((1, 8)), 1, np.zeros((1, 4, 4)), np.zeros((1, 4)))
    np.testing.assert_allclose(lam[0], 0.0, atol=1e-9 * np.abs(Pd).max())


def test_belief_means_keep_a_singular_belief_where_it_was():
    prev = np.array([[9.0, 9.0, 9.0, 9.0]] * 3)
    good = np.diag([4.0, 3.0, 2.0, 1.0])
    rank1 = np.outer([1.0, 2.0, 0.0, 1.0], [1.0, 2.0, 0.0, 1.0]) + 1e-14 * np.eye(4)
    lopsided = np.diag([1e12, 1.0, 1.0, 1.0])  # pivot 1 < 1e-9 · 1e12: rounding noise
    lam = np.stack([good, rank1, lopsided])
    eta = np.array([[4.0, 6.0, 2.0, 1.0]] * 3)
    mu, bad = ref_mod.belief_means(lam, eta, prev)
    assert bad.tolist() == [False, True, True]
    np.testing.assert_allclose(mu[0], [1.0, 2.0, 1.0, 1.0])
    np.testing.assert_array_equal(mu[1:], prev[1:])


# -- the planner beside the reference --------------------------------------------------------
#: robots spawned mid-run (step: start, goal, radius); the second is smaller than the config
SPAWNS = {30: ([-9.0, 1.0], [9.0, -1.0], None), 40: ([9.0, 3.0], [-2.0, 0.0], 0.8)}


def _team(cls, cfg, eps: float = 0.0):
    """Six robots on a circle of radius 7 m crossing to the opposite side (every start
    shifted by ``eps`` m along x, goals not)."""
    sim = cls(cfg)
    for i in range(6):
        a = 2 * np.pi * i / 6 + 0.1
        start = np.array([7 * np.cos(a), 7 * np.sin(a)])
        sim.spawn(start + [eps, 0.0], -start)
    return sim


def _step(sim, t: int) -> None:
    if t in SPAWNS:
        start, goal, radius = SPAWNS[t]
        sim.spawn(start, goal, radius=radius)
    sim.step()


def _gap(a, b) -> float:
    """Largest |difference| of any robot's state, horizon state or horizon means."""
    assert [r.rid for r in a.robots] == [r.rid for r in b.robots]
    return max(
        max(
            np.abs(x.state - y.state).max(),
            np.abs(x.horizon - y.horizon).max(),
            np.abs(x.mean - y.mean).max(),
        )
        for x, y in zip(a.robots, b.robots, strict=True)
    )


def _rounding_twin(cfg: RefConfig) -> IndependentPlanner:
    """The reference with its Schur complements solved by LU instead of its pseudo-inverse:
    the same numbers, rounded another way."""
    return IndependentPlanner(cfg, inverse="solve")


def _run(kw: dict, steps: int, twins: tuple[str, ...] = ()):
    """Planner and reference side by side. Returns per-step gaps ``{"ref": (steps,), ...}``
    (``twins`` add the gaps of the planner to the reference with the engine's noise floor,
    ``"floor"``, and of the reference to its :func:`_rounding_twin`, ``"twin"``), the
    simulator and the reference. Topology and arrivals are asserted equal at every step."""
    sim = _team(Simulator, PlannerConfig.gbpplanner_circle(**kw))
    ref = _team(IndependentPlanner, RefConfig(**kw))
    others = {
        "floor": _team(lambda c: IndependentPlanner(c, floor=1e-12), RefConfig(**kw)),
        "twin": _team(_rounding_twin, RefConfig(**kw)),
    }
    others = {k: v for k, v in others.items() if k in twins}
    gaps = {k: [] for k in ("ref", *others)}
    for t in range(steps):
        _step(sim, t)
        _step(ref, t)
        gaps["ref"].append(_gap(sim, ref))
        for k, x in others.items():
            _step(x, t)
            gaps[k].append(_gap(ref, x) if k == "twin" else _gap(sim, x))
        snap, rec = sim.links[-1][1], ref.records[-1]
        np.testing.assert_array_equal(snap.pairs, rec.pairs, err_msg=f"links at step {t}")
        np.testing.assert_array_equal(snap.up, rec.up, err_msg=f"up links at step {t}")
        np.testing.assert_array_equal(snap.radio_off, rec.radio_off, err_msg=f"radios at {t}")
        assert [r.arrived for r in sim.robots] == [r.arrived for r in ref.robots]
    return {k: np.array(v) for k, v in gaps.items()}, sim, ref


def _exercised(
    ref: IndependentPlanner, gamma: float, leash_held: bool, small_arrives: bool = True
) -> None:
    """The run did what the comparison claims to cover."""
    recs = ref.records
    sets = [{tuple(p) for p in r.pairs.tolist()} for r in recs]
    came = set().union(*(b - a for a, b in zip(sets, sets[1:], strict=False)))
    went = set().union(*(a - b for a, b in zip(sets, sets[1:], strict=False)))
    assert came and went, "links must appear and disappear"
    assert came & went, "some pair must lose its link and get a new one (or the reverse)"
    contacts = set().union(*(r.contacts for r in recs))
    assert {6, 7} <= contacts, "the robots spawned mid-run must interact"
    assert sum(r.active_ends for r in recs) > 1000
    if small_arrives:  # (within its own 0.8 m radius of its goal)
        assert next(r for r in ref.robots if r.rid == 7).arrived, "the 0.8 m robot arrives"
    stale = sum(r.stale_sends for r in recs)
    if gamma > 0:
        assert stale > 100, "radios must be off while robots are in contact"
        assert any(r.radio_off.size and r.stale_sends for r in recs)
    else:
        assert stale == 0
    if leash_held:
        assert any(r.held for r in recs), "the horizon leash must hold some robot"


LONG_RUNS = {
    # weaker inter-robot factors and a 4 s horizon: 1e-12 perturbations stay ~1e-12
    "gamma0": dict(comms_failure=0.0),
    "gamma0.4": dict(comms_failure=0.4),
    # internal passes after the last external one (what a down link keeps is from
    # that pass), the horizon leash engaged, radios off
    "gamma0.4-TE4-leash": dict(comms_failure=0.4, external_iterations=4, horizon_leash=1.1),
}


def _per_step(g: np.ndarray) -> str:
    return f"largest {g.max():.2e} at step {int(np.argmax(g))}; per step: " + " ".join(
        f"{x:.0e}" for x in g
    )


@pytest.mark.parametrize("name", list(LONG_RUNS))
def test_planner_matches_independent_reference(name):
    """120 steps, every robot's state, horizon state and means: within 1e-9 of the
    reference (measured: 1.6e-10 at one step of the γ = 0 run, ~4e-12 elsewhere), and
    within 2e-11 of it once it also drops message entries below 1e-12 of the factor's
    block as the engine does (measured: <= 5e-12 at every step)."""
    kw = dict(r_comms=R_COMMS, seed=4, sigma_inter_robot=0.3, horizon=4.0, **LONG_RUNS[name])
    gaps, _, ref = _run(kw, 120, twins=("floor",))
    assert gaps["ref"].max() < TOL, f"{name}: " + _per_step(gaps["ref"])
    assert gaps["floor"].max() < 2e-11, f"{name} (noise floor): " + _per_step(gaps["floor"])
    _exercised(ref, kw["comms_failure"], leash_held="leash" in name)


def test_default_configuration_parts_only_as_rounding_does():
    """gbpplanner's circle (PlannerConfig.gbpplanner_circle()), first timestep, ``n``
    iterations: the planner and the reference differ as much as the reference differs from
    its rounding twin (ratio 1.0-1.5 at every ``n``), while that difference grows ~10x per
    iteration (to ~1e-4 m at ``n = 10``): rounding amplified by undamped GBP, not semantics."""
    ratios, spread = [], []
    for n in range(1, 11):
        kw = dict(internal_iterations=n, external_iterations=n)
        sim = _team(Simulator, PlannerConfig.gbpplanner_circle(**kw))
        ref = _team(IndependentPlanner, RefConfig(**kw))
        alt = _team(_rounding_twin, RefConfig(**kw))
        for x in (sim, ref, alt):
            x.step()
        gap, own = _gap(sim, ref), _gap(ref, alt)
        if n <= 2:
            assert gap < 1e-10, (n, gap)
        ratios.append(gap / own)
        spread.append(own)
    assert max(ratios) < 3.0, ratios
    assert spread[-1] > 1e4 * spread[0], spread  # the instability that forbids 1e-9


def test_default_strengths_match_within_their_rounding_spread(seed: int = 4, steps: int = 120):
    """The paper's factor strengths and horizon over 120 steps (one external iteration per
    timestep, radios off 40 %): at every step the gap is within 3x of how far the
    reference moves from its rounding twin (measured: ratio <= 2.5, gap <= 8e-11)."""
    kw = dict(r_comms=R_COMMS, seed=seed, comms_failure=0.4, external_iterations=1)
    gaps, _, ref = _run(kw, steps, twins=("twin",))
    gap, own = gaps["ref"], gaps["twin"]
    bad = np.flatnonzero(gap > np.maximum(TOL, 3.0 * own))
    assert bad.size == 0, f"steps {bad.tolist()}: gaps {gap[bad]}, twin spread {own[bad]}"
    _exercised(ref, 0.4, leash_held=False, small_arrives=False)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 5])
@pytest.mark.parametrize("name", ["gamma0.4", "gamma0.4-TE4-leash"])
def test_planner_matches_independent_reference_more_seeds(name, seed):
    kw = dict(r_comms=R_COMMS, seed=seed, sigma_inter_robot=0.3, horizon=4.0, **LONG_RUNS[name])
    gaps, _, ref = _run(kw, 200, twins=("floor",))
    assert gaps["ref"].max() < TOL, _per_step(gaps["ref"])
    assert gaps["floor"].max() < 2e-11, _per_step(gaps["floor"])
    _exercised(ref, kw["comms_failure"], leash_held="leash" in name)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 5])
def test_default_strengths_more_seeds(seed):
    test_default_strengths_match_within_their_rounding_spread(seed, 200)
