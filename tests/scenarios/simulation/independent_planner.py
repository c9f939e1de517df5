"""An independent reference of the distributed GBP planner (open world, ``mode="local"``).

Written from the planner's *stated* semantics with numpy alone: nothing here imports
``gbp_gtsam`` (its own horizon grid, schedule, factor math, Schur-complement messages,
beliefs, links, radios and motion), so agreeing with it checks the design as well as the
batched implementation. Where the project stores two directed copies of every
inter-robot factor, this keeps **one factor per pair of robots and horizon step that
sends to both variables** (joint BP), with per-end memory for what a broken radio link
hides. Units: m, s, m/s; a state is ``[x, y, vx, vy]``.

Rules implemented (``PlannerConfig`` defaults as of the branch point in brackets):

* **Horizon grid.** ``t0 = r / (2 v)`` (r: the config's radius [1 m], v [2 m/s]),
  ``H = floor(T / t0 + 1e-9)`` (T [10 s]); integer steps ``0, 1, 2, 3, 5, 7, 9, 12, ...``
  (each gap used three times, then one larger), the last clipped to ``H``. Variable ``k``
  is the state ``t0·step_k`` seconds ahead; ``Δt_k = t0·(step_{k+1} − step_k)``.
* **Schedule** "interleave-evenly": with ``n = max(T_I, T_E)`` [10, 10] iterations,
  iteration ``i`` runs an internal pass if ``i ∈ floor(arange(T_I)·n/T_I)`` and an
  external pass likewise for ``T_E``; internal first when both.
* **Spawn.** State ``[start, 0, 0]`` (at rest); horizon state
  ``[start + u·min(v T, dist), u v]`` (``u`` the unit vector to the goal, zero when
  ``dist <= 1e-12``); means interpolated linearly (all four components) by
  ``step_k / step_{K-1}``. Robots keep their spawn order; ids count from 0.
* **Radios.** ``rng = numpy.random.default_rng(seed)`` once; when ``γ > 0`` every timestep
  draws ``rng.random(N) >= γ`` (True: on) for the ``N`` robots in spawn order.
* **Links.** Every pair of robots whose *current states* are within ``r_comms`` (``<=``)
  has one inter-robot factor per ``k = 1..K-1``, whatever the radios (no handshake); it is
  *up* when both radios are on. A pair that leaves range loses its factors (messages and
  memories); coming back it starts afresh. ``d_safe = 2.2·(r_a + r_b)/2``.
* **Pose anchors**: unary factors at variable 0 (the current state) and ``K-1`` (the
  horizon state) with precision ``σ_p⁻² I`` [σ_p = 1e-15: 1e30]; their message is their
  potential.
* **Dynamics factor** (``k``, ``k+1``): ``e = [p_k + Δt v_k − p_{k+1}; v_k − v_{k+1}]``,
  precision the inverse of the white-noise-acceleration covariance
  ``σ_d² [[Δt³/3, Δt²/2], [Δt²/2, Δt]] ⊗ I₂`` [σ_d = 0.1] (inverted numerically here; the
  unit tests compare it with the closed form). Linear: potential ``Λ = Jᵀ Q⁻¹ J``, ``η = 0``.
* **Inter-robot factor** between ``x_a = a_k`` and ``x_b = b_k``, linearised at
  ``(x_a⁰, x_b⁰)``: ``ρ = |p_a − p_b|``; silent (sends nothing) when ``ρ >= d_safe``;
  else ``h = 1 − ρ/d_safe``, ``J = [−gᵀ, 0, 0, gᵀ, 0, 0]`` with
  ``g = (p_a − p_b)/(d_safe ρ)``, potential ``Λ = λ JᵀJ``, ``η = λ Jᵀ(J x⁰ − h)``,
  ``λ = σ_i⁻²`` [σ_i = 0.01]. Coincident positions (``ρ < 1e-9``) are outside this
  reference (an error).
* **Messages** (every factor, every end): factor potential times the incoming message
  on the other slot, the other slot integrated out: ``M = Λ_rr + C``,
  ``Λ_s = Λ_ss − Λ_sr M⁺ Λ_rs``, ``η_s = η_s − Λ_sr M⁺ (η_r + c)`` (symmetrised).
  The incoming message from a variable is its belief minus this factor's message to it.
* **Memory across timesteps.** Every message persists from one timestep to the next
  (dynamics factors; inter-robot factors of pairs still linked, with what their ends
  heard); only the anchors' messages move with their targets. A timestep starts from the
  beliefs of those messages.
* **Beliefs**: sum of a variable's incoming messages. **Means**: ``Λ⁻¹η``, except that a
  belief whose Cholesky pivot ``j`` is ``<= 1e-12·Λ_jj`` or ``<= 1e-9·max_i Λ_ii``
  (rounding noise of a rank-deficient sum) keeps its whole previous mean.
* **Internal pass**: every dynamics factor of every robot recomputes both messages at
  once from the beliefs of the previous pass; beliefs are re-summed.
* **External pass**: means are solved from the current beliefs, then every inter-robot
  factor recomputes its message to each end (all at once), and beliefs are re-summed.
  The end that receives at ``a_k`` linearises at ``(μ_a, b's mean)`` and uses ``b``'s
  incoming message; when the link is **up** that is ``μ_b`` and the fresh ``belief_b −
  (message to b)``, and the end *hears* them: the view and the incoming message are
  stored, refreshed at every external pass while up (so what is kept is the last
  external pass's, taken from the beliefs that pass started from). When the link is
  **down** the end linearises at ``(μ_a, stored view of b)`` and uses the stored incoming
  message (its own side stays fresh: "recompute"). Both ends of a link hear together
  (up is symmetric); an end that never heard the other sends nothing (with zero
  incoming precision ``b`` is free and integrating it out leaves nothing:
  ``Λ_s = λ j_a j_aᵀ (1 − j_bᵀ(j_b j_bᵀ)⁺ j_b) = 0``, unit-tested). Each end decides
  silence (``ρ >= d_safe``) at its own linearisation point.
* **Warm start.** In the first timestep after a robot's spawn, before any pass, its
  dynamics messages are the exact BP messages of its own anchored chain (two anchors +
  dynamics factors: a tree, so one forward and one backward sweep), and its means are
  that chain's belief means.
* **Motion** (after the passes): the new state is the plan interpolated linearly between
  the two horizon variables bracketing ``dt_sim`` [0.1 s]. The horizon state's position
  moves ``u·min(v, dist)·dt_sim`` toward the goal (``dist``, ``u`` from the old horizon
  position) unless it is more than ``horizon_leash·v·T`` [1.2] from the new state's
  position (strict), and its velocity becomes ``u·min(v, dist)`` in both cases (held or
  not). A robot has arrived once its new state is within (``<``) its own radius of its
  goal: a flag only (it keeps planning and can be pushed off its goal; others still avoid
  it). (The Simulator adds the plan's increment to the state,
  ``state + plan(dt) − μ_0``; the same to ~1e-26 m, ``μ_0`` being anchored at 1e30.)

Numerics: the Schur complements use a symmetric eigen-decomposition pseudo-inverse that
drops eigenvalues ``<= 1e-12`` times the largest. For a positive semi-definite potential
``Λ`` and incoming ``C``, ``null(M) = null(Λ_rr) ∩ null(C)``; on ``null(Λ_rr)`` the blocks
``Λ_sr`` and ``η_r`` vanish (PSD block property; ``η = Λ x⁰ − λ Jᵀ h`` with ``J`` zero
there) and a Gaussian message's ``c`` lies in the range of ``C``. So every right-hand side lies in
``range(M)`` and *any* generalised inverse gives the same message: the pseudo-inverse here
and the engine's Cholesky with floored pivots ("marginalise", whose floored pivots only
ever meet rounding-sized components) both integrate the free directions out, which carry
nothing. Means are ``solve(Λ, η)`` directly, which the engine's Newton step
``μ + Λ⁻¹(η − Λμ)`` equals in exact arithmetic.

Two options exist for the tests: ``floor=1e-12`` also applies the engine's
cancellation-noise rule (message precision entries ``<= 1e-12`` of the factor's own block
set to zero, ``docs/gbp.md`` "Cleaning"; off by default: it is a numerical choice, not a
rule of the planner), and ``inverse="solve"`` solves the Schur complements by LU instead
of the pseudo-inverse: the same messages rounded differently, to measure how far rounding
alone moves a run.

"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

Array = np.ndarray

#: Eigenvalues of ``M`` below this fraction of its largest are treated as zero.
PINV_RTOL = 1e-12
#: A belief's Cholesky pivot at or below this fraction of its own diagonal entry is singular.
PIVOT_TOL = 1e-12
#: ... or at or below this fraction of the belief's largest diagonal entry.
RANK_TOL = 1e-9


@dataclass(frozen=True)
class RefConfig:
    """The planner parameters this reference supports (SI units)."""

    radius: float = 1.0
    v_target: float = 2.0
    horizon: float = 10.0
    dt: float = 0.1
    r_comms: float = 20.0
    comms_failure: float = 0.0
    internal_iterations: int = 10
    external_iterations: int = 10
    sigma_pose: float = 1e-15
    sigma_dynamics: float = 0.1
    sigma_inter_robot: float = 0.01
    safety_multiplier: float = 2.2
    horizon_leash: float = 1.2
    seed: int = 0


# -- the horizon and the schedule ---------------------------------------------------------
def horizon_grid(radius: float, v: float, T: float) -> tuple[float, Array]:
    """``(t0, steps)``: the time unit (s) and the ``(K,)`` integer steps of the horizon."""
    t0 = radius / (2.0 * v)
    H = math.floor(T / t0 + 1e-9)
    if H < 1:
        raise ValueError(f"horizon of {T} s is shorter than one step of {t0} s")
    steps, gap, used = [0], 1, 0
    while steps[-1] < H:
        steps.append(min(steps[-1] + gap, H))
        used += 1
        if used == 3:
            gap, used = gap + 1, 0
    return t0, np.array(steps)


def interleave_evenly(T_I: int, T_E: int) -> tuple[Array, Array]:
    """``(internal, external)`` ``(n,)`` bool masks over ``n = max(T_I, T_E)`` iterations."""
    n = max(T_I, T_E)
    masks = []
    for count in (T_I, T_E):
        m = np.zeros(n, dtype=bool)
        m[[int(math.floor(i * n / count)) for i in range(count)]] = True
        masks.append(m)
    return masks[0], masks[1]


# -- factor math ---------------------------------------------------------------------------
def dynamics_potential(dts: Array, sigma: float) -> Array:
    """``(B, 8, 8)`` potentials ``Jᵀ Q⁻¹ J`` of constant-velocity factors over ``dts`` s."""
    dts = np.asarray(dts, dtype=float)
    B = dts.size
    Q = np.zeros((B, 4, 4))
    A = np.tile(np.eye(4), (B, 1, 1))
    for i in (0, 1):  # x then y: position i, velocity i + 2
        Q[:, i, i] = dts**3 / 3.0
        Q[:, i, i + 2] = Q[:, i + 2, i] = dts**2 / 2.0
        Q[:, i + 2, i + 2] = dts
        A[:, i, i + 2] = dts
    W = np.linalg.inv(sigma**2 * Q)
    J = np.concatenate([A, np.tile(-np.eye(4), (B, 1, 1))], axis=2)  # (B, 4, 8)
    P = np.einsum("bri,brs,bsj->bij", J, W, J)
    return 0.5 * (P + P.transpose(0, 2, 1))


def inter_robot_potential(
    xa: Array, xb: Array, d_safe: Array, sigma: float
) -> tuple[Array, Array, Array]:
    """Linearisation of inter-robot factors at ``(xa, xb)`` ``(B, 4)`` each.

    Returns ``active`` ``(B,)`` (``ρ < d_safe``), potentials ``Λ`` ``(B, 8, 8)`` and
    ``η`` ``(B, 8)`` over ``[x_a, x_b]`` (zero where silent).
    """
    r = xa[:, :2] - xb[:, :2]
    rho = np.sqrt((r * r).sum(axis=1))
    active = rho < d_safe
    if np.any(active & (rho < 1e-9)):
        raise ValueError("coincident robots: outside the independent reference's scope")
    B = xa.shape[0]
    J = np.zeros((B, 8))
    safe_rho = np.where(active, rho, 1.0)
    g = r / (d_safe * safe_rho)[:, None]
    J[:, 0:2] = -g
    J[:, 4:6] = g
    J[~active] = 0.0
    h = np.where(active, 1.0 - rho / d_safe, 0.0)
    lam = 1.0 / sigma**2
    x0 = np.concatenate([xa, xb], axis=1)
    P = lam * J[:, :, None] * J[:, None, :]
    q = lam * J * ((J * x0).sum(axis=1) - h)[:, None]
    return active, P, q


def psd_pinv(M: Array, rtol: float = PINV_RTOL) -> Array:
    """Pseudo-inverse of symmetric PSD matrices ``(B, n, n)``: eigenvalues ``<= rtol`` times
    the largest are dropped."""
    w, V = np.linalg.eigh(0.5 * (M + M.transpose(0, 2, 1)))
    top = np.abs(w).max(axis=1, keepdims=True)
    keep = w > rtol * top
    inv = np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)
    return (V * inv[:, None, :]) @ V.transpose(0, 2, 1)


def message(
    P: Array, q: Array, s: int, C: Array, c: Array, inverse: str = "pinv", floor: float = 0.0
) -> tuple[Array, Array]:
    """Message of binary potentials ``(P, q)`` ``(B, 8, 8), (B, 8)`` onto slot ``s`` (0 or
    1) given the incoming ``(C, c)`` ``(B, 4, 4), (B, 4)`` on the other slot.

    ``inverse``: ``"pinv"`` (:func:`psd_pinv`) or ``"solve"`` (LU, for a non-singular
    ``M`` only): the same message rounded differently (tests use it to measure how far
    rounding alone moves a run). ``floor`` > 0: precision entries ``<= floor`` times the
    largest entry of ``P``'s own block are set to zero, and ``η`` on rows left without
    precision (the engine's cancellation-noise rule, ``docs/gbp.md`` "Cleaning", at
    ``floor = 1e-12``)."""
    S = slice(4 * s, 4 * s + 4)
    R = slice(4 - 4 * s, 8 - 4 * s)
    M = P[:, R, R] + C
    Psr = P[:, S, R]
    rhs = np.concatenate([Psr.transpose(0, 2, 1), (q[:, R] + c)[:, :, None]], axis=2)
    if inverse == "pinv":
        X = psd_pinv(M) @ rhs
    elif inverse == "solve":
        X = np.linalg.solve(M, rhs)
    else:
        raise ValueError(f"inverse must be 'pinv' or 'solve', got {inverse!r}")
    lam = P[:, S, S] - Psr @ X[:, :, :4]
    lam = 0.5 * (lam + lam.transpose(0, 2, 1))
    eta = q[:, S] - (Psr @ X[:, :, 4:])[:, :, 0]
    if floor > 0.0:
        thr = floor * np.abs(P[:, S, S]).max(axis=(1, 2))
        lam = np.where(np.abs(lam) <= thr[:, None, None], 0.0, lam)
        eta = np.where((lam != 0.0).any(axis=2), eta, 0.0)
    return lam, eta


def belief_means(lam: Array, eta: Array, previous: Array) -> tuple[Array, Array]:
    """Means ``(V, 4)`` of beliefs ``(V, 4, 4), (V, 4)``; a belief with a singular pivot
    keeps its ``previous`` mean. Returns the means and the ``(V,)`` deficient flags."""
    V, n, _ = lam.shape
    L = np.zeros_like(lam)
    diag = np.abs(np.einsum("bii->bi", lam))
    scale = RANK_TOL * diag.max(axis=1)
    bad = np.zeros(V, dtype=bool)
    for j in range(n):
        s = lam[:, j, j] - (L[:, j, :j] ** 2).sum(axis=1)
        singular = ~(s > np.maximum(PIVOT_TOL * diag[:, j], scale))
        bad |= singular
        L[:, j, j] = np.sqrt(np.where(singular, 1.0, s))
        for i in range(j + 1, n):
            L[:, i, j] = (lam[:, i, j] - (L[:, i, :j] * L[:, j, :j]).sum(axis=1)) / L[:, j, j]
    out = previous.copy()
    ok = ~bad
    if ok.any():
        out[ok] = np.linalg.solve(lam[ok], eta[ok][:, :, None])[:, :, 0]
    return out, bad


# -- the team ------------------------------------------------------------------------------
@dataclass
class RefRobot:
    """One robot: its state, horizon state, plan and its dynamics factors' messages."""

    rid: int
    radius: float
    goal: Array
    state: Array
    horizon: Array
    mean: Array  # (K, 4)
    dyn_lam: Array  # (K-1, 2, 4, 4): messages to variable k (slot 0) and k+1 (slot 1)
    dyn_eta: Array  # (K-1, 2, 4)
    planned: bool = False
    arrived: bool = False


@dataclass
class RefPair:
    """The inter-robot factors of one linked pair ``(rid_a < rid_b)``, ``m = K - 1`` of them.

    End 0 receives at ``a_k``, end 1 at ``b_k``; per end: its message, and what it last
    heard of the other end while the link was up (incoming message and view).
    """

    a: int
    b: int
    d_safe: float
    msg_lam: Array  # (m, 2, 4, 4)
    msg_eta: Array  # (m, 2, 4)
    inc_lam: Array  # (m, 2, 4, 4): incoming heard at end e from the other variable
    inc_eta: Array  # (m, 2, 4)
    view: Array  # (m, 2, 4): the other variable's mean as heard at end e
    heard: bool = False


@dataclass
class StepRecord:
    """What one timestep did, by robot id (for tests to show what a run exercised).

    ``pairs`` ``(P, 2)`` linked pairs ``a < b``, sorted; ``up`` ``(P,)``; ``radio_off``
    sorted ids; ``active_ends`` / ``stale_sends``: factor ends (summed over external
    passes) that sent a message, and those of them across a down link (from what they
    heard before); ``contacts``: ids that received an inter-robot message; ``held``: ids
    whose horizon state the leash held.
    """

    pairs: Array
    up: Array
    radio_off: Array
    active_ends: int = 0
    stale_sends: int = 0
    contacts: frozenset = frozenset()
    held: frozenset = frozenset()


@dataclass
class IndependentPlanner:
    """The distributed planner, rebuilt from its rules (see the module docstring)."""

    cfg: RefConfig = field(default_factory=RefConfig)
    #: how Schur complements invert, and their noise floor (see :func:`message`)
    inverse: str = "pinv"
    floor: float = 0.0

    def __post_init__(self) -> None:
        c = self.cfg
        self.t0, self.steps = horizon_grid(c.radius, c.v_target, c.horizon)
        self.K = int(self.steps.size)
        self.dts = self.t0 * np.diff(self.steps).astype(float)
        self.P_dyn = dynamics_potential(self.dts, c.sigma_dynamics)  # (K-1, 8, 8)
        self.lam_pose = 1.0 / c.sigma_pose**2
        self.rng = np.random.default_rng(c.seed)
        self.robots: list[RefRobot] = []
        self.pairs: dict[tuple[int, int], RefPair] = {}
        self.records: list[StepRecord] = []
        self._next = 0

    # -- robots ------------------------------------------------------------------------
    def spawn(self, start, goal, radius: float | None = None) -> int:
        start = np.asarray(start, dtype=float).reshape(2)
        goal = np.asarray(goal, dtype=float).reshape(2)
        c = self.cfg
        d = goal - start
        dist = float(np.sqrt(d @ d))
        u = d / dist if dist > 1e-12 else np.zeros(2)
        state = np.concatenate([start, [0.0, 0.0]])
        horizon = np.concatenate([start + u * min(c.v_target * c.horizon, dist), u * c.v_target])
        w = (self.steps / self.steps[-1])[:, None]
        K = self.K
        rob = RefRobot(
            self._next,
            c.radius if radius is None else float(radius),
            goal,
            state,
            horizon,
            (1.0 - w) * state + w * horizon,
            np.zeros((K - 1, 2, 4, 4)),
            np.zeros((K - 1, 2, 4)),
        )
        self._next += 1
        self.robots.append(rob)
        return rob.rid

    def _anchors(self, rob: RefRobot) -> tuple[tuple[Array, Array], tuple[Array, Array]]:
        lp = self.lam_pose
        return (lp * np.eye(4), lp * rob.state), (lp * np.eye(4), lp * rob.horizon)

    def warm_start(self, rob: RefRobot) -> None:
        """The exact BP messages and belief means of ``rob``'s anchored chain."""
        K, P = self.K, self.P_dyn
        (L0, e0), (LK, eK) = self._anchors(rob)
        q = np.zeros((1, 8))
        C, c = L0, e0  # what variable k tells factor k (forward sweep)
        for k in range(K - 1):
            lam, eta = message(P[k : k + 1], q, 1, C[None], c[None], self.inverse, self.floor)
            rob.dyn_lam[k, 1], rob.dyn_eta[k, 1] = lam[0], eta[0]
            C, c = lam[0], eta[0]
        C, c = LK, eK  # what variable k + 1 tells factor k (backward sweep)
        for k in range(K - 2, -1, -1):
            lam, eta = message(P[k : k + 1], q, 0, C[None], c[None], self.inverse, self.floor)
            rob.dyn_lam[k, 0], rob.dyn_eta[k, 0] = lam[0], eta[0]
            C, c = lam[0], eta[0]
        bl, be = self.chain_beliefs([rob])
        rob.mean = belief_means(bl[0], be[0], rob.mean)[0]
        rob.planned = True

    def chain_beliefs(self, robots: list[RefRobot]) -> tuple[Array, Array]:
        """Anchors plus dynamics messages per variable, ``(N, K, 4, 4), (N, K, 4)``."""
        K = self.K
        lam = np.zeros((len(robots), K, 4, 4))
        eta = np.zeros((len(robots), K, 4))
        for i, rob in enumerate(robots):
            (L0, e0), (LK, eK) = self._anchors(rob)
            lam[i, 0] += L0
            eta[i, 0] += e0
            lam[i, K - 1] += LK
            eta[i, K - 1] += eK
            lam[i, : K - 1] += rob.dyn_lam[:, 0]
            eta[i, : K - 1] += rob.dyn_eta[:, 0]
            lam[i, 1:] += rob.dyn_lam[:, 1]
            eta[i, 1:] += rob.dyn_eta[:, 1]
        return lam, eta

    # -- one timestep --------------------------------------------------------------------
    def _update_links(self, radio: Array) -> tuple[list[RefPair], Array, Array, Array]:
        """Pairs in range now (factors created or deleted); their slots and up flags."""
        c = self.cfg
        slot = {r.rid: i for i, r in enumerate(self.robots)}
        pos = np.array([r.state[:2] for r in self.robots]).reshape(-1, 2)
        now = set()
        for i in range(len(self.robots)):
            for j in range(i + 1, len(self.robots)):
                if math.hypot(*(pos[i] - pos[j])) <= c.r_comms:
                    ra, rb = self.robots[i], self.robots[j]
                    now.add((min(ra.rid, rb.rid), max(ra.rid, rb.rid)))
        for key in list(self.pairs):
            if key not in now:
                del self.pairs[key]  # out of range: the factors go
        m = self.K - 1
        for key in sorted(now - set(self.pairs)):
            ra, rb = self.robots[slot[key[0]]], self.robots[slot[key[1]]]
            self.pairs[key] = RefPair(
                key[0],
                key[1],
                c.safety_multiplier * 0.5 * (ra.radius + rb.radius),
                np.zeros((m, 2, 4, 4)),
                np.zeros((m, 2, 4)),
                np.zeros((m, 2, 4, 4)),
                np.zeros((m, 2, 4)),
                np.zeros((m, 2, 4)),
            )
        pairs = [self.pairs[k] for k in sorted(self.pairs)]
        ia = np.array([slot[p.a] for p in pairs], dtype=np.int64)
        ib = np.array([slot[p.b] for p in pairs], dtype=np.int64)
        up = radio[ia] & radio[ib] if pairs else np.zeros(0, bool)
        return pairs, ia, ib, up

    def step(self) -> None:
        """Plan (radios, links, warm start, the schedule's passes), then move."""
        c, K = self.cfg, self.K
        N = len(self.robots)
        if N == 0:
            return
        radio = self.rng.random(N) >= c.comms_failure if c.comms_failure > 0 else np.ones(N, bool)
        pairs, ia, ib, up = self._update_links(radio)
        for rob in self.robots:
            if not rob.planned:
                self.warm_start(rob)
        m = K - 1
        F = len(pairs) * m  # inter-robot factors: row p·m + k − 1 is pair p's at step k
        # the timestep's working arrays (written back at the end)
        dyn_lam = np.stack([r.dyn_lam for r in self.robots])  # (N, m, 2, 4, 4)
        dyn_eta = np.stack([r.dyn_eta for r in self.robots])
        row_k = np.tile(np.arange(1, K), len(pairs))
        slot_of = (np.repeat(ia, m), np.repeat(ib, m))  # robot slot of each end's variable
        up_f = np.repeat(up, m)
        if F:
            ir_lam = np.concatenate([p.msg_lam for p in pairs])  # (F, 2, 4, 4) per end
            ir_eta = np.concatenate([p.msg_eta for p in pairs])
            inc_lam = np.concatenate([p.inc_lam for p in pairs])
            inc_eta = np.concatenate([p.inc_eta for p in pairs])
            view = np.concatenate([p.view for p in pairs])  # (F, 2, 4)
            heard = np.repeat([p.heard for p in pairs], m)
            d_safe = np.repeat([p.d_safe for p in pairs], m)
        anchors = [self._anchors(r) for r in self.robots]

        def beliefs() -> tuple[Array, Array]:
            lam = np.zeros((N, K, 4, 4))
            eta = np.zeros((N, K, 4))
            for i, ((L0, e0), (LK, eK)) in enumerate(anchors):
                lam[i, 0] += L0
                eta[i, 0] += e0
                lam[i, K - 1] += LK
                eta[i, K - 1] += eK
            lam[:, :m] += dyn_lam[:, :, 0]
            eta[:, :m] += dyn_eta[:, :, 0]
            lam[:, 1:] += dyn_lam[:, :, 1]
            eta[:, 1:] += dyn_eta[:, :, 1]
            if F:
                for e in (0, 1):
                    np.add.at(lam, (slot_of[e], row_k), ir_lam[:, e])
                    np.add.at(eta, (slot_of[e], row_k), ir_eta[:, e])
            return lam, eta

        means = np.stack([r.mean for r in self.robots])  # (N, K, 4)

        def solve(lam: Array, eta: Array) -> Array:
            out, _ = belief_means(lam.reshape(-1, 4, 4), eta.reshape(-1, 4), means.reshape(-1, 4))
            return out.reshape(N, K, 4)

        bl, be = beliefs()
        stale_sends = active_ends = 0
        contacts: set[int] = set()
        Pd = np.broadcast_to(self.P_dyn, (N, m, 8, 8)).reshape(-1, 8, 8)
        qd = np.zeros((N * m, 8))
        internal, external = interleave_evenly(c.internal_iterations, c.external_iterations)
        for run_i, run_e in zip(internal, external, strict=True):
            if run_i:
                # incoming: belief minus the factor's own message, both slots
                C0 = (bl[:, :m] - dyn_lam[:, :, 0]).reshape(-1, 4, 4)
                c0 = (be[:, :m] - dyn_eta[:, :, 0]).reshape(-1, 4)
                C1 = (bl[:, 1:] - dyn_lam[:, :, 1]).reshape(-1, 4, 4)
                c1 = (be[:, 1:] - dyn_eta[:, :, 1]).reshape(-1, 4)
                l0, e0 = message(Pd, qd, 0, C1, c1, self.inverse, self.floor)
                l1, e1 = message(Pd, qd, 1, C0, c0, self.inverse, self.floor)
                dyn_lam = np.stack([l0, l1], axis=1).reshape(N, m, 2, 4, 4)
                dyn_eta = np.stack([e0, e1], axis=1).reshape(N, m, 2, 4)
                bl, be = beliefs()
            if not run_e:
                continue
            means = solve(bl, be)
            if not F:
                continue
            mu = [means[slot_of[e], row_k] for e in (0, 1)]  # (F, 4): each end's variable
            # what end e hears from the other variable: its belief minus the message to it
            fresh_lam = [bl[slot_of[1 - e], row_k] - ir_lam[:, 1 - e] for e in (0, 1)]
            fresh_eta = [be[slot_of[1 - e], row_k] - ir_eta[:, 1 - e] for e in (0, 1)]
            new_lam = np.zeros_like(ir_lam)
            new_eta = np.zeros_like(ir_eta)
            for e in (0, 1):
                # what end e knows of the other variable: fresh if up, as heard if down
                other = np.where(up_f[:, None], mu[1 - e], view[:, e])
                C = np.where(up_f[:, None, None], fresh_lam[e], inc_lam[:, e])
                cv = np.where(up_f[:, None], fresh_eta[e], inc_eta[:, e])
                xa, xb = (mu[0], other) if e == 0 else (other, mu[1])
                active, Pf, qf = inter_robot_potential(xa, xb, d_safe, c.sigma_inter_robot)
                sends = active & (up_f | heard)  # never heard: the other end is free
                if sends.any():
                    lam, eta = message(
                        Pf[sends], qf[sends], e, C[sends], cv[sends], self.inverse, self.floor
                    )
                    new_lam[sends, e], new_eta[sends, e] = lam, eta
                active_ends += int(sends.sum())
                stale_sends += int((sends & ~up_f).sum())
                contacts.update(self.robots[i].rid for i in np.unique(slot_of[e][sends]))
                # an up link hears: the other variable's mean and incoming message
                inc_lam[up_f, e] = fresh_lam[e][up_f]
                inc_eta[up_f, e] = fresh_eta[e][up_f]
                view[up_f, e] = mu[1 - e][up_f]
            heard = heard | up_f
            ir_lam, ir_eta = new_lam, new_eta
            bl, be = beliefs()
        means = solve(bl, be)
        # write back
        for i, rob in enumerate(self.robots):
            rob.dyn_lam, rob.dyn_eta = dyn_lam[i].copy(), dyn_eta[i].copy()
            rob.mean = means[i].copy()
        for j, p in enumerate(pairs):
            rows = slice(j * m, (j + 1) * m)
            p.msg_lam, p.msg_eta = ir_lam[rows].copy(), ir_eta[rows].copy()
            p.inc_lam, p.inc_eta = inc_lam[rows].copy(), inc_eta[rows].copy()
            p.view, p.heard = view[rows].copy(), bool(heard[j * m])
        rids = np.array([r.rid for r in self.robots])
        held = self._move()
        self.records.append(
            StepRecord(
                np.array([[p.a, p.b] for p in pairs], dtype=np.int64).reshape(-1, 2),
                up.copy(),
                np.sort(rids[~radio]),
                active_ends,
                stale_sends,
                frozenset(contacts),
                frozenset(held),
            )
        )

    def _move(self) -> list[int]:
        """Move every robot (see the module docstring); returns the ids held by the leash."""
        c = self.cfg
        held_ids = []
        times = self.t0 * self.steps
        k = int(np.searchsorted(times, c.dt, side="right") - 1)
        k = min(max(k, 0), self.K - 2)
        w = (c.dt - times[k]) / (times[k + 1] - times[k])
        for rob in self.robots:
            rob.state = (1.0 - w) * rob.mean[k] + w * rob.mean[k + 1]
            d = rob.goal - rob.horizon[:2]
            dist = float(np.sqrt(d @ d))
            speed = min(c.v_target, dist)
            u = d / dist if dist > 1e-12 else np.zeros(2)
            lead = rob.horizon[:2] - rob.state[:2]
            held = c.horizon_leash > 0 and float(np.sqrt(lead @ lead)) > (
                c.horizon_leash * c.v_target * c.horizon
            )
            if held:
                held_ids.append(rob.rid)
            pos = rob.horizon[:2] + (0.0 if held else 1.0) * u * speed * c.dt
            rob.horizon = np.concatenate([pos, u * speed])
            g = rob.goal - rob.state[:2]
            if float(np.sqrt(g @ g)) < rob.radius:
                rob.arrived = True
        return held_ids
