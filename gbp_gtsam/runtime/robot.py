"""One robot's share of the distributed planner: its horizon graph, its factors, its
copies of the inter-robot factors, and the messages it exchanges with its neighbours.

The arithmetic is the batched :class:`~gbp_gtsam.scenarios.simulation.simulator.Simulator`'s, per
robot (the semantics of docs/gbp.md and docs/scenarios.md):

* ``K`` variables ``[x, y, vx, vy]``; two pose anchors (messages = potentials), ``K-1``
  linear dynamics factors, ``K-2`` obstacle and (mode ``pt``) tracking factors.
* For every neighbour ``j`` and ``k = 1..K-1`` a *directed copy* of the inter-robot
  factor ``(own_k, j_k)`` that sends to ``own_k`` only. Its incoming message on the
  other end is what ``j`` sends over the network: ``j``'s belief at ``k`` minus the
  message of ``j``'s twin copy, and ``j``'s mean at ``k`` (the linearisation point).
* An internal pass updates the robot's own factors; an external pass first posts, per
  neighbour whose link is up, the ``(K-1, 24)`` message block (:meth:`outgoing`), then
  receives what arrived (:meth:`external_pass`) and updates the inter-robot copies. A
  copy that received nothing fresh keeps its stale incoming message and stale view of
  the other robot (``down_link="recompute"``), or does not update (``"freeze"``).

All the robot's factors of one kind are updated in one batched numpy call. Only the
numerical primitives (the factor kinds' linearisation, ``chol_solve``) are shared with
the batched engine. Units: m, s, m/s.
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gbp_gtsam.factors import DistanceField, FactorKind
from gbp_gtsam.gaussian import PIVOT_TOL, chol_solve
from gbp_gtsam.scenarios.planning.config import PlannerConfig
from gbp_gtsam.scenarios.planning.horizon import UNARY, HorizonTerm, variables
from gbp_gtsam.scenarios.planning.robots import step_dts
from gbp_gtsam.scenarios.planning.terms import horizon_model

Array = np.ndarray

#: message entries below this fraction of the factor's own block are cancellation noise
#: (the batched engine's ``_NOISE``)
NOISE = 1e-12
#: floats per horizon step in a message block: precision (16), information (4), mean (4)
BLOCK = 24


@dataclass(frozen=True)
class Neighbour:
    """A neighbour as the coordinator tells it for one timestep.

    ``up``: both radios on (messages flow this timestep); ``d_safe`` m; ``seen``:
    ``(K-1, 4)`` the neighbour's means, given for a link that is new and down (where the
    batched planner's copy first looks), else None.
    """

    rid: int
    up: bool
    d_safe: float
    seen: Array | None = None


class _Link:
    """This robot's ``K-1`` copies of the inter-robot factor toward one neighbour."""

    def __init__(self, m: int, d_safe: float, seen: Array | None) -> None:
        self.msg_lam = np.zeros((m, 4, 4))
        self.msg_eta = np.zeros((m, 4))
        self.inc_lam = np.zeros((m, 4, 4))  # what the neighbour sent last
        self.inc_eta = np.zeros((m, 4))
        self.seen = np.zeros((m, 4)) if seen is None else np.array(seen, dtype=float)
        self.d_safe = float(d_safe)
        self.up = True


def solve(A: Array, Y: Array, singular: str, rank_tol: float = 0.0) -> tuple[Array, Array]:
    """:func:`~gbp_gtsam.gaussian.chol_solve` batch first: ``A`` ``(B, n, n)``, ``Y``
    ``(B, n, k)`` -> ``X`` ``(B, n, k)``, ``deficient`` ``(B,)``. Matrices whose Cholesky
    pivots all pass ``chol_solve``'s test are solved by LAPACK (the same numbers to
    rounding, much faster for a few small matrices); the others by ``chol_solve``."""
    B = A.shape[0]
    X = np.empty(Y.shape)
    bad = np.ones(B, dtype=bool)
    if B:
        try:
            L = np.linalg.cholesky(A)
        except np.linalg.LinAlgError:
            L = None
        if L is not None:
            piv = np.diagonal(L, axis1=1, axis2=2) ** 2
            d0 = np.diagonal(A, axis1=1, axis2=2)
            floor = PIVOT_TOL * np.abs(d0)
            if rank_tol > 0.0:
                floor = np.maximum(floor, rank_tol * np.abs(d0).max(axis=1, keepdims=True))
            bad = ~np.all(piv > floor, axis=1)
    deficient = np.zeros(B, dtype=bool)
    if not bad.any():  # the usual case: no masks, no copies
        return np.linalg.solve(A, Y), deficient
    good = ~bad
    if good.any():
        X[good] = np.linalg.solve(A[good], Y[good])
    if bad.any():
        Xb, deficient[bad] = chol_solve(
            np.ascontiguousarray(A[bad].transpose(1, 2, 0)),
            np.ascontiguousarray(Y[bad].transpose(1, 2, 0)),
            singular=singular,
            rank_tol=rank_tol,
        )
        X[bad] = Xb.transpose(2, 0, 1)
    return X, deficient


def schur_to(P: Array, q: Array, inc_lam: Array, inc_eta: Array, s: int) -> tuple[Array, Array]:
    """Messages of binary factors ``(B, 8, 8)``, ``(B, 8)`` to slot ``s`` given the
    incoming messages ``(B, 4, 4)``, ``(B, 4)`` on the other slot (integrated out, a
    singular direction marginalised), cancellation noise zeroed."""
    r = 1 - s
    Ls, Lr = slice(4 * s, 4 * s + 4), slice(4 * r, 4 * r + 4)
    M = P[:, Lr, Lr] + inc_lam
    rhs = np.concatenate([P[:, Lr, Ls], (q[:, Lr] + inc_eta)[:, :, None]], axis=2)
    X, _ = solve(M, rhs, "marginalise")
    Psr = P[:, Ls, Lr]
    lam = P[:, Ls, Ls] - Psr @ X[:, :, :4]
    eta = q[:, Ls] - np.einsum("bij,bj->bi", Psr, X[:, :, 4])
    scale = np.abs(P[:, Ls, Ls]).max(axis=(1, 2))
    lam = np.where(np.abs(lam) <= NOISE * scale[:, None, None], 0.0, lam)
    dead = ~np.any(lam != 0.0, axis=2)
    return lam, np.where(dead, 0.0, eta)


class RobotPlanner:
    """One robot's planner state and passes (no transport: see :mod:`.local`).

    Its graph is the configuration's
    :class:`~gbp_gtsam.scenarios.planning.horizon.HorizonModel`: the anchored chain, its own
    terms (obstacle, tracking, a user's unary or steps factors) and its copies of the
    inter-robot factor toward its neighbours (a user's ``pairs`` factors are refused, see
    :func:`check_supported`).

    Args:
        cfg: the planner's parameters (``damping`` must be 0).
        rid: the robot's id; ``radius`` m; ``field``: the map (None: no obstacles);
        path: ``(n, 2)`` global path (mode ``pt``).
    """

    def __init__(
        self,
        cfg: PlannerConfig,
        rid: int,
        radius: float,
        field: DistanceField | None = None,
        path: Array | None = None,
    ) -> None:
        check_supported(cfg)
        self.cfg, self.rid, self.radius = cfg, int(rid), float(radius)
        self.path = None if path is None else np.asarray(path, dtype=float)
        t0, steps = cfg.timesteps()
        self.K = K = int(steps.size)
        self.dts = step_dts(t0, steps)
        self.internal, self.external = cfg.planning.passes()
        self.model = horizon_model(cfg, field)
        # the inter-robot factor: the only pairs term (check_supported), its reach param
        # (d_safe) given per neighbour by the coordinator
        self.pair_term = self.model.pairs[0]
        self.inter = self.pair_term.kind
        self.segments = np.zeros(K, dtype=np.int64)
        self.own: list[tuple[HorizonTerm, FactorKind, Array]] = []
        for term in self.model.own:
            ks = variables(term.on, K)
            if not ks.size:
                continue
            try:
                self.own.append((term, term.bind([self]), ks))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"robot {rid}: term {term.name!r}: {exc}") from None
        zero = np.zeros((K - 1, 4))
        dyn = self.model.dynamics.linearize((zero, zero), {"dt": self.dts})
        self.dyn_P = np.asarray(dyn.lam)  # (K-1, 8, 8), linear: fixed
        self.dyn_q = np.zeros((K - 1, 8))
        self.lam_p = 1.0 / cfg.planning.sigma_pose**2
        self.mean = np.zeros((K, 4))
        self.iterations = 0
        self.links: dict[int, _Link] = {}
        self.fresh = True
        self.reset()

    # -- state ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget every message (a new or restarted robot)."""
        K = self.K
        self.dyn = _zero_step_messages(K - 1)  # to k, to k+1
        #: per own term, its messages: unary (lam, eta) on its variables; steps the four
        #: of the dynamics' layout (to k, to k+1)
        self.msgs: list[list[Array]] = [
            _zero_step_messages(ks.size) if not term.unary
            else [np.zeros((ks.size, 4, 4)), np.zeros((ks.size, 4))]
            for term, _, ks in self.own
        ]
        self.links = {}
        self.targets = np.zeros((2, 4))
        self.bel_lam = np.zeros((K, 4, 4))
        self.bel_eta = np.zeros((K, 4))
        self.fresh = True

    def begin(
        self,
        state: Array,
        horizon: Array,
        neighbours: list[Neighbour],
        mean: Array | None = None,
        segments: Array | None = None,
        iterations: int | None = None,
    ) -> None:
        """Start a timestep: anchors at ``state`` and ``horizon`` ``(4,)``, the links of
        ``neighbours`` (new ones start empty, gone ones are forgotten); ``mean`` ``(K, 4)``,
        ``segments`` ``(K,)`` and ``iterations`` set a new robot's starting point."""
        if mean is not None:
            self.mean = np.array(mean, dtype=float).reshape(self.K, 4)
        if segments is not None:
            self.segments = np.array(segments, dtype=np.int64).reshape(self.K)
        if iterations is not None:
            self.iterations = int(iterations)
        self.targets = np.stack([np.asarray(state, float), np.asarray(horizon, float)])
        want = {n.rid: n for n in neighbours}
        for rid in [r for r in self.links if r not in want]:
            del self.links[rid]
        for rid in sorted(want):
            n = want[rid]
            if rid not in self.links:
                self.links[rid] = _Link(self.K - 1, n.d_safe, n.seen)
            self.links[rid].up = bool(n.up)
            self.links[rid].d_safe = float(n.d_safe)
        self._beliefs()
        if self.fresh:
            if self.cfg.planning.warm_start:
                for _ in range(self.K - 1):  # the anchored chain is a tree: exact
                    self._dynamics()
                    self._beliefs()
            self.fresh = False

    # -- passes --------------------------------------------------------------------------
    def internal_pass(self) -> None:
        """The robot's own factors update (dynamics, obstacle, tracking)."""
        self._own()
        self._beliefs()

    def outgoing(self) -> dict[int, Array]:
        """Per neighbour whose link is up, the ``(K-1, 24)`` block it receives: per
        ``k = 1..K-1`` this robot's belief minus its copy's message (precision row-major,
        information), then its mean."""
        out = {}
        for rid, ln in self.links.items():
            if not ln.up:
                continue
            blk = np.empty((self.K - 1, BLOCK))
            blk[:, :16] = (self.bel_lam[1:] - ln.msg_lam).reshape(-1, 16)
            blk[:, 16:20] = self.bel_eta[1:] - ln.msg_eta
            blk[:, 20:24] = self.mean[1:]
            out[rid] = blk
        return out

    def external_pass(self, received: dict[int, Array]) -> None:
        """Receive ``received`` (neighbour id -> ``(K-1, 24)`` block; a neighbour absent
        is not heard this pass: its copies keep what they heard last), then update the
        inter-robot copies (and, with ``external_updates="all"``, the own factors)."""
        for rid, blk in received.items():
            ln = self.links.get(rid)
            if ln is None:
                continue
            ln.inc_lam = blk[:, :16].reshape(-1, 4, 4).copy()
            ln.inc_eta = blk[:, 16:20].copy()
            ln.seen = blk[:, 20:24].copy()
        if self.cfg.planning.external_updates == "all":
            self._own()
        self._inter()
        self._beliefs()

    def plan(self, exchange: Callable[[dict[int, Array]], dict[int, Array]]) -> Array:
        """The timestep's schedule with ``exchange(outgoing) -> received`` at each
        external pass (a synchronous transport); returns the means ``(K, 4)``."""
        for run_i, run_e in zip(self.internal, self.external, strict=True):
            if run_i:
                self.internal_pass()
            if run_e:
                self.external_pass(exchange(self.outgoing()))
        return self.mean

    # -- factor updates ------------------------------------------------------------------
    def _own(self) -> None:
        """The dynamics and the own terms' messages from the same beliefs (a delayed term
        stays off while the robot is younger than its delay)."""
        iterations = self.iterations
        if self.model.delayed:  # the batched planner counts passes with a delayed term only
            self.iterations += 1
        dyn = self._dynamics_messages()
        for j, (term, kind, ks) in enumerate(self.own):
            if term.delay is not None and iterations < term.delay:
                continue  # (its messages stay what they were: zero for a new robot)
            params = term.instance_params([self], ks)
            if term.unary:
                xs = [self.mean[ks]]
            else:
                xs = [self.mean[ks], self.mean[ks + 1]]
            state = kind.advance(xs, params)
            if state is not None:
                params = {**params, **state}
                term.keep([self], params)
            lin = kind.linearize(xs, params)
            act = np.asarray(lin.active, bool)
            lam = np.where(act[:, None, None], lin.lam, 0.0)
            eta = np.where(act[:, None], lin.eta, 0.0)
            if term.unary:
                self.msgs[j] = [lam, eta]
            else:
                self.msgs[j] = self._step_messages(lam, eta, self.msgs[j], ks)
        self.dyn = dyn

    def _dynamics(self) -> None:
        self.dyn = self._dynamics_messages()

    def _dynamics_messages(self) -> list[Array]:
        if self.K < 2:
            return self.dyn
        return self._step_messages(self.dyn_P, self.dyn_q, self.dyn, np.arange(self.K - 1))

    def _step_messages(self, P: Array, q: Array, msgs: list[Array], ks: Array) -> list[Array]:
        """Messages of binary factors on ``(k, k+1)`` for ``ks`` (potentials ``P``
        ``(B, 8, 8)``, ``q`` ``(B, 8)``) from the beliefs minus their own last ``msgs``."""
        l0, e0, l1, e1 = msgs
        inc0 = (self.bel_lam[ks] - l0, self.bel_eta[ks] - e0)  # from variable k
        inc1 = (self.bel_lam[ks + 1] - l1, self.bel_eta[ks + 1] - e1)  # from variable k+1
        n0 = schur_to(P, q, *inc1, s=0)
        n1 = schur_to(P, q, *inc0, s=1)
        return [n0[0], n0[1], n1[0], n1[1]]

    def _inter(self) -> None:
        """Every inter-robot copy (one batch) sends to its own variable."""
        freeze = self.cfg.planning.down_link == "freeze"
        rids = [r for r, ln in self.links.items() if not (freeze and not ln.up)]
        if not rids or self.K < 2:
            return
        m = self.K - 1
        lk = [self.links[r] for r in rids]
        xa = np.tile(self.mean[1:], (len(lk), 1))
        xb = np.concatenate([ln.seen for ln in lk])
        ds = np.repeat([ln.d_safe for ln in lk], m)
        lin = self.inter.linearize([xa, xb], {str(self.pair_term.reach): ds})
        act = np.asarray(lin.active, bool)
        lam = np.zeros((act.size, 4, 4))
        eta = np.zeros((act.size, 4))
        if act.any():
            il = np.concatenate([ln.inc_lam for ln in lk])[act]
            ie = np.concatenate([ln.inc_eta for ln in lk])[act]
            lam[act], eta[act] = schur_to(
                np.asarray(lin.lam)[act], np.asarray(lin.eta)[act], il, ie, s=0
            )
        for i, ln in enumerate(lk):
            ln.msg_lam = lam[i * m : (i + 1) * m]
            ln.msg_eta = eta[i * m : (i + 1) * m]

    def _beliefs(self) -> None:
        """Beliefs from the messages, and each mean's Newton step (held where rank-deficient)."""
        K = self.K
        lam = np.zeros((K, 4, 4))
        eta = np.zeros((K, 4))
        lam[0] += self.lam_p * np.eye(4)
        eta[0] += self.lam_p * self.targets[0]
        lam[K - 1] += self.lam_p * np.eye(4)
        eta[K - 1] += self.lam_p * self.targets[1]
        if K > 1:
            lam[:-1] += self.dyn[0]
            eta[:-1] += self.dyn[1]
            lam[1:] += self.dyn[2]
            eta[1:] += self.dyn[3]
        for on in UNARY:  # the unary terms of a placement summed first, then added
            msgs = [m for (t, _, _), m in zip(self.own, self.msgs, strict=True) if t.on == on]
            if msgs:
                idx = variables(on, K)
                lam[idx] += functools.reduce(operator.add, [m[0] for m in msgs])
                eta[idx] += functools.reduce(operator.add, [m[1] for m in msgs])
        for (term, _, ks), m in zip(self.own, self.msgs, strict=True):
            if not term.unary:  # steps: to k, to k+1
                lam[ks] += m[0]
                eta[ks] += m[1]
                lam[ks + 1] += m[2]
                eta[ks + 1] += m[3]
        for ln in self.links.values():
            lam[1:] += ln.msg_lam
            eta[1:] += ln.msg_eta
        self.bel_lam, self.bel_eta = lam, eta
        r = eta - np.einsum("kij,kj->ki", lam, self.mean)
        X, deficient = solve(lam, r[:, :, None], "hold", self.cfg.planning.rank_tolerance)
        step = np.where(deficient[:, None], 0.0, X[:, :, 0])
        self.mean = self.mean + step


def _zero_step_messages(n: int) -> list[Array]:
    """Zero messages of ``n`` binary step factors: to k ``(n, 4, 4)``, ``(n, 4)``, to k+1."""
    return [np.zeros((n, 4, 4)), np.zeros((n, 4)), np.zeros((n, 4, 4)), np.zeros((n, 4))]


def check_supported(cfg: PlannerConfig) -> None:
    """Raise ValueError for planner options the per-robot runtime does not implement."""
    damp = [
        (n, getattr(cfg.planning, n))
        for n in ("damping", "inter_robot_damping", "obstacle_damping")
        if getattr(cfg.planning, n) not in (None, 0.0)
    ]
    if damp:
        raise ValueError(
            "the networked runtime implements undamped messages only; got "
            + ", ".join(f"PlannerConfig.planning.{n}={v}" for n, v in damp)
            + " (expected 0)"
        )
    if cfg.run.solver != "gbp":
        raise ValueError(
            f"the networked runtime runs GBP; got PlannerConfig.run.solver={cfg.run.solver!r}"
        )
    pairs = [f for f in cfg.planning.factors if f.on == "pairs"]
    if pairs:
        raise ValueError(
            f"planning.factors: {', '.join(repr(f.name) for f in pairs)} (on = 'pairs'): the "
            "per-robot runtimes carry only the inter-robot factor over their radio links; "
            "run robot-pair factors in-process (the batched planner, or solver = 'lm')"
        )
