"""The batched GBP engine of a team's horizon graphs, kept and edited across timesteps.

The planner's solve (scenario → robots → links → **engine** → means → motion → record).
Every robot owns ``K`` horizon variables and the groups its
:class:`~gbp_gtsam.scenarios.planning.horizon.HorizonModel` declares: the chain (two pose
anchors, ``K-1`` dynamics factors) and its own terms (obstacle, tracking, a user's). For
every pair of robots within ``r_comms``, every ``pairs`` term and every ``k = 1..K-1``,
each robot owns a *directed copy* of the term's factor ``(own_k, other_k)`` that only
sends to its own variable; the message it receives from ``other_k`` is the other robot's
belief minus the message of the twin copy, so the batch is exactly BP on the joint graph
(one factor per pair per k). A link whose radios are not both on keeps its stale incoming
message and its stale view of the other robot's mean (the linearisation point,
:class:`~gbp_gtsam.scenarios.planning.copies.SeenCopy`).

All robots' factors run in one :class:`~gbp_gtsam.solvers.GBPEngine`, kept while the
robots are the same: each timestep the anchors move and the copies of pairs that came or
went are redefined in their slots (:mod:`~gbp_gtsam.scenarios.planning.slots`); a spawn or
despawn builds a new engine and carries surviving factors' messages over by factor
identity. :meth:`TeamEngine.solve` runs one timestep's schedule (internal and external
passes) on it. Groups are laid out as: anchors, dynamics, the own terms, the ``pairs``
terms (each in the model's order).
"""

# long module: TeamEngine is one class: the slot table of directed copies, the carry-over of
# messages on spawn/despawn and the timestep's passes edit the same engine state (its pieces
# without that state live in slots.py and copies.py).

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from gbp_gtsam.factors import FactorKind
from gbp_gtsam.scenarios.planning.config import PlannerConfig
from gbp_gtsam.scenarios.planning.horizon import HorizonModel, HorizonTerm, variables
from gbp_gtsam.scenarios.planning.links import Links
from gbp_gtsam.scenarios.planning.robots import Robot
from gbp_gtsam.scenarios.planning.slots import (
    NearCopies,
    ReachWatch,
    copy_layout,
    fit_slots,
    fresh_slots,
)
from gbp_gtsam.scenarios.planning.warm import WarmChains
from gbp_gtsam.solvers.engine import EngineOptions, GBPEngine, noise_levels
from gbp_gtsam.solvers.engine.state import GroupState
from gbp_gtsam.solvers.engine.types import RefreshMap
from gbp_gtsam.solvers.graph import FactorGroup, Variables

Array = np.ndarray
#: below this many copies (slots times ``K - 1``) a pairs group tests every copy at every
#: external pass: a watch's fixed cost per pass is more than it saves
WATCH_MIN_COPIES = 8192
#: timesteps without a watch after a check found most of a group's slots awake (robots
#: packed within reach of each other's horizons: the watch would cost more than it saves)
WATCH_PAUSE = 10
#: ... or after a watch that went stale having served fewer external passes than this
WATCH_USEFUL = 5
#: a snapshot of what every live up copy of a pairs group heard at the last external pass
Heard = dict[str, Any]


def _send(g: FactorGroup) -> Array:
    """A pairs group's ``send`` table ``(B, 2)`` (every group of copies has one)."""
    if g.send is None:
        raise TypeError(f"group {g.label!r} has no send table (not a group of copies)")
    return g.send


def _echo(g: FactorGroup) -> Array:
    """A pairs group's ``echo`` table ``(B, 2)`` (every group of copies has one)."""
    if g.echo is None:
        raise TypeError(f"group {g.label!r} has no echo table (not a group of copies)")
    return g.echo


class TeamEngine:
    """The planner's batched engine over all robots (see the module docstring).

    Args:
        config: the planner's parameters.
        model: the robots' horizon graph (:class:`HorizonModel`).
        dts: ``(K-1,)`` s, the gaps between the horizon variables.

    Attributes:
        engine: the current :class:`GBPEngine` (None before the first solve).
        kinds: per own term's name, the kind its group was built with (the tracking
            factor holds the robots' paths).
    """

    #: keep a :class:`~gbp_gtsam.scenarios.planning.slots.ReachWatch` per pairs group with a
    #: reach, so that an external pass tests only the copies that can be within it (False:
    #: every copy at every pass, the same candidates; for benchmarks/bench_junction.py)
    watch_reach = True
    #: a link down in two timesteps in a row keeps what its copies hold (False: formed
    #: again at every timestep, the same values; for benchmarks/bench_junction.py)
    skip_kept_receptions = True

    def __init__(self, config: PlannerConfig, model: HorizonModel, dts: Array) -> None:
        self.cfg = config
        self.model = model
        self.dts = dts
        self.K = int(dts.size) + 1
        self.robots: Sequence[Robot] = []  # the robots of the current solve, slot order
        self.engine: GBPEngine | None = None
        self.kinds: dict[str, FactorKind] = {}
        n_own = len(model.own)
        self._own_g = list(range(2, 2 + n_own))  # group indices of the own terms
        self._pair_g = list(range(2 + n_own, 2 + n_own + len(model.pairs)))
        self._carry: dict[str, Any] | None = None
        self._heard: dict[int, Heard] = {}  # receptions left for later (see _solve_gbp)
        self._watch: dict[int, ReachWatch] = {}  # per pairs group, kept with the slot table
        self._pause: dict[int, int] = {}  # per pairs group, timesteps left without a watch
        self._engine_rng = np.random.default_rng(0)  # unused: the planner's engine has no dropout
        self._dyn_block = self._dynamics_block()
        self._options = EngineOptions(
            damping=config.planning.damping,
            relinearize="always",
            rank_tolerance=config.planning.rank_tolerance,
        )
        self._chains = WarmChains(
            self.K,
            self._chain_groups,
            self._load_linear,
            self._reset_anchors,
            self._options,
            self._engine_rng,
        )

    def solve(self, robots: Sequence[Robot], links: Links) -> Array:
        """One timestep's GBP for ``robots`` (slot order, their ``mean`` the start) linked
        by ``links``; returns the means ``(N, K, 4)``. New robots' ``mean`` is set to their
        warm start (see :meth:`_warm_start`); every robot's ``iterations`` is counted, and
        what the terms carry between timesteps (the tracking segments) is kept in them."""
        self.robots = robots
        means = self._solve_gbp(links)
        eng = self.engine
        assert eng is not None
        for g, term in zip(self._own_g, self.model.own, strict=True):
            term.keep(robots, eng.group_params(g))
        return means

    @property
    def tracking(self) -> FactorKind | None:
        """The kind of the ``tracking`` term's group in the current engine, or None."""
        return self.kinds.get("tracking")

    def _dynamics_block(self) -> tuple[Array, Array, list[Array]]:
        """One robot's dynamics potentials ``(8, 8, K-1)`` (and their noise levels): the
        factors are linear and ``dt`` is fixed, so they are the same every timestep."""
        K = self.K
        if K < 2:
            return np.zeros((8, 8, 0)), np.zeros((8, 0)), [np.zeros(0), np.zeros(0)]
        zero = np.zeros((K - 1, 4))
        lin = self.model.dynamics.linearize((zero, zero), {"dt": self.dts})
        lam = np.ascontiguousarray(np.moveaxis(lin.lam, 0, -1))
        eta = np.zeros((8, K - 1))  # J x0 - e(x0) = 0 for e = J x
        noise = noise_levels(lam, (4, 4))
        return lam, eta, noise

    def _load_linear(self, eng: GBPEngine, N: int) -> None:
        """Dynamics potentials without linearising (linear, fixed ``dt``)."""
        lam, eta, noise = self._dyn_block
        eng.load_potentials(
            1, np.tile(lam, (1, 1, N)), np.tile(eta, (1, N)), [np.tile(x, N) for x in noise]
        )

    # -- the engine of a timestep ---------------------------------------------------------
    def _build(self, links: Links) -> tuple[GBPEngine, Links]:
        """The engine for the current robots and links, messages carried over, and the
        links as laid out in its slot table (:mod:`~gbp_gtsam.scenarios.planning.slots`).

        While the robots are the same (no spawn, no despawn) the previous engine is
        kept: its anchors move, and the copies of pairs that came or went are redefined
        in place (every other copy keeps its messages where they are). Otherwise a new
        engine is built and every surviving factor's messages are copied over.
        """
        K, N = self.K, len(self.robots)
        rid = np.array([r.rid for r in self.robots], dtype=np.int64)
        means = np.stack([r.mean for r in self.robots]).reshape(N * K, 4)
        targets = np.stack(
            [np.stack([r.state for r in self.robots]), np.stack([r.horizon for r in self.robots])],
            axis=1,
        ).reshape(2 * N, 4)
        old = self._carry
        same = old is not None and np.array_equal(old["rid"], rid)
        table = self._refit(old["engine"], links, means) if old is not None and same else None
        if table is not None:
            assert old is not None
            eng = old["engine"]
        else:
            self._watch = {}  # a new slot table: the next external pass checks
            table = fresh_slots(links)
            pairs = [self._pair_group(j, table, means) for j in range(len(self._pair_g))]
            if old is not None and same:  # the same robots: only the pairs groups are rebuilt
                eng = old["engine"]
                for g, group in zip(self._pair_g, pairs, strict=True):
                    old_gs, arrays = eng.replace_group(g, group)
                    self._carry_links(eng, g, table, old_gs, arrays[0], old["table"].code)
            else:
                eng = self._new_engine(means, targets, pairs)
                self._carry_robots(eng, rid)
                if self.cfg.planning.warm_start:
                    self._warm_start(eng, rid)
                for g in self._pair_g:
                    gi = eng.groups[g]
                    gi.sent[:] = False  # new copies hold no message yet and start silent
                    gi.active[:] = False
                if old is not None:
                    o = old["engine"]
                    arrays = (o.classes[0].msg, o.classes[0].inc)
                    for g in self._pair_g:
                        self._carry_links(eng, g, table, o.groups[g], arrays, old["table"].code)
        edited = None
        if same:
            eng.set_means(np.arange(N * K), means)
            eng.set_group_params("pose", target=targets)
            edited = [0, *self._pair_g]  # the anchors' and the copies' messages
        # a copy whose link is down sees the other robot where it last heard of it
        for g in self._pair_g:
            eng.set_group_params(g, stale=np.repeat(~table.up, K - 1))
        self._reset_anchors(eng)
        eng.refresh_beliefs(means=False, groups=edited)
        self._carry = {"engine": eng, "rid": rid, "table": table}
        return eng, table

    def _slot_rows(self, j: int, table: Links, slots: Array, means: Array) -> dict[str, Any]:
        """The copies of pairs term ``j`` in ``slots`` of ``table``: their rows and
        definitions (a free slot's copies send nothing and echo themselves)."""
        m = self.K - 1
        d: dict[str, Any] = copy_layout(table, slots, self.K)
        radii = np.array([r.radius for r in self.robots])
        own = self.model.pairs[j].pair_params(radii[table.a[slots]], radii[table.b[slots]])
        d["params"] = {
            **{k: np.repeat(v, m, axis=0) for k, v in own.items()},
            "stale": np.zeros(d["rows"].size, dtype=bool),
            "seen": np.take(means, d["var"][:, 1], 0),
        }
        return d

    def _refit(self, eng: GBPEngine, links: Links, means: Array) -> Links | None:
        """Fit ``links`` into the kept engine's slots (:func:`fit_slots`) and redefine the
        copies of the slots that changed. Returns the new table, or None when the free
        slots do not suffice (or far outnumber the pairs: time to compact)."""
        assert self._carry is not None
        fit = fit_slots(self._carry["table"], links)
        if fit is None:
            return None
        table = fit.table
        # a kept copy whose link is now down uses what it heard last (formed now where
        # that was left for later at the last external pass); one whose link was down
        # last timestep too already holds it (nothing since changed its incoming message
        # or its view: both are read, never refreshed, across a down link)
        m = self.K - 1
        old_up = self._carry["table"].up
        went = fit.found & ~links.up
        went[went] = old_up[fit.slot[went]] if self.skip_kept_receptions else True
        stale = fit.slot[np.flatnonzero(went)]
        cl = eng.classes[0]
        for g in self._pair_g:
            if stale.size:
                rows = (stale[:, None] * m + np.arange(m)).ravel()
                self._keep_received(eng, g, eng.groups[g], cl.msg, cl.inc, rows, rows)
        redo = fit.redo()
        for watch in self._watch.values():
            watch.redo(redo)
        if redo.size:
            for j, g in enumerate(self._pair_g):
                d = self._slot_rows(j, table, redo, means)
                eng.set_group_rows(g, d["rows"], d["var"], d["send"], d["echo"], d["params"])
        return table

    def _pair_group(self, j: int, table: Links, means: Array) -> FactorGroup:
        """The copies of pairs term ``j`` over a slot table (pair-major: copy
        ``p * (K-1) + k - 1`` of slot ``p``)."""
        term = self.model.pairs[j]
        d = self._slot_rows(j, table, np.arange(table.code.size), means)
        return FactorGroup(
            term.name,
            (4, 4),
            d["var"],
            kind=term.copy(term.bind(self.robots)),
            params=d["params"],
            send=d["send"],
            echo=d["echo"],
            damping=term.damping,
        )

    def _chain_groups(self, n: int, targets: Array) -> list[FactorGroup]:
        """The linear chains of ``n`` robots (``K`` variables each, robot-major): their two
        pose anchors (``targets`` ``(2 n, 4)``: start and horizon state per robot) and
        ``K - 1`` dynamics factors."""
        K = self.K
        base = np.arange(n)[:, None] * K
        return [
            FactorGroup(
                "pose",
                (4,),
                (base + np.array([0, K - 1])).reshape(-1, 1),
                kind=self.model.anchor,
                params={"target": targets},
            ),
            FactorGroup(
                "dynamics",
                (4, 4),
                np.stack([base + np.arange(K - 1), base + np.arange(1, K)], axis=-1).reshape(-1, 2),
                kind=self.model.dynamics,
                params={"dt": np.tile(self.dts, n)},
            ),
        ]

    def _own_group(self, term: HorizonTerm) -> FactorGroup:
        """The instances of a robot's own term for every robot (robot-major)."""
        K, N = self.K, len(self.robots)
        ks = variables(term.on, K)
        base = np.arange(N)[:, None] * K
        dims: tuple[int, ...]
        if term.unary:
            var, dims = (base + ks).reshape(-1, 1), (4,)
        else:  # steps: (k, k + 1)
            var, dims = np.stack([base + ks, base + ks + 1], axis=-1).reshape(-1, 2), (4, 4)
        kind = term.bind(self.robots)
        self.kinds[term.name] = kind
        return FactorGroup(
            term.name,
            dims,
            var,
            kind=kind,
            params=term.instance_params(self.robots, ks),
            damping=term.damping,
        )

    def _new_engine(self, means: Array, targets: Array, pairs: list[FactorGroup]) -> GBPEngine:
        """A fresh engine: variables, the robots' own groups, then the ``pairs`` groups."""
        K, N = self.K, len(self.robots)
        V = N * K
        variables_ = Variables(
            np.arange(V, dtype=np.int64), np.full(V, 4), np.ones(V, bool), means
        )
        groups = self._chain_groups(N, targets)
        groups.extend(self._own_group(term) for term in self.model.own)
        groups.extend(pairs)
        eng = GBPEngine(variables_, groups, self._options, rng=self._engine_rng)
        self._load_linear(eng, N)
        return eng

    def _carry_robots(self, eng: GBPEngine, rid: Array) -> None:
        """Copy the robots' own factors' messages (all but the anchors, reset later)
        from the previous engine, for robots present in both."""
        if self._carry is None:
            return
        o = self._carry["engine"]
        _, new_slot, old_slot = np.intersect1d(rid, self._carry["rid"], return_indices=True)
        for g in (1, *self._own_g):  # the groups between the anchors and the copies
            per = eng.groups[g].g.size // max(len(rid), 1)
            j = np.arange(per)
            nr = (new_slot[:, None] * per + j).ravel()
            orow = (old_slot[:, None] * per + j).ravel()
            for s in range(len(eng.groups[g].g.dims)):
                eng.set_messages(g, s, nr, o.messages(g, s, orow))

    def _warm_start(self, eng: GBPEngine, rid: Array) -> None:
        """Give robots new to the engine the exact beliefs of their own anchored chain.

        A new robot's messages start at zero: for its first iterations its middle
        variables know nothing of its two anchors (information travels one variable per
        iteration along the chain), and its nonlinear factors (tracking, obstacle,
        inter-robot), relinearised at every update, then act on beliefs made of their
        own rank-1 potentials alone and can drive the means anywhere (tens of metres in
        one iteration, robots at 100+ m/s one timestep after spawning). So, as a robot
        would on its own hardware before it starts planning, its linear chain (the two
        pose anchors and the dynamics factors) is solved first: ``K - 1`` iterations of
        GBP on that tree give its exact marginals (:class:`WarmChains`, which keeps the
        chain engines). Those dynamics messages and means are loaded for the new robots;
        every other factor starts as before.
        """
        if self.K < 2:
            return
        known = self._carry["rid"] if self._carry is not None else np.zeros(0, np.int64)
        new = np.flatnonzero(~np.isin(rid, known))
        if new.size == 0:
            return
        K, n = self.K, new.size
        var = (new[:, None] * K + np.arange(K)).ravel()
        start = np.ascontiguousarray(eng.classes[0].mean[:, var].T)
        targets = eng.group_params("pose")["target"].reshape(-1, 2, 4)[new].reshape(2 * n, 4)
        msg0, msg1, mean = self._chains.solve(start, targets)
        rows = (new[:, None] * (K - 1) + np.arange(K - 1)).ravel()
        for s, msgs in enumerate((msg0, msg1)):
            eng.set_messages(1, s, rows, msgs)
        eng.set_means(var, mean.T)
        for j, slot in enumerate(new):
            self.robots[int(slot)].mean = np.ascontiguousarray(mean[:, j * K : (j + 1) * K].T)

    def _carry_links(
        self,
        eng: GBPEngine,
        g: int,
        links: Links,
        ogi: GroupState,
        arrays: tuple[Array, Array],
        old_code: Array,
    ) -> None:
        """Copy the surviving copies' state of pairs group ``g`` from the previous group
        ``ogi`` (its class arrays ``(msg, inc)``): messages of copies that hold one,
        incoming messages of copies whose link is now down (an up copy receives before it
        sends), the stale views, and which copies are silent (all new copies are)."""
        gi = eng.groups[g]
        gi.sent[:] = False
        gi.active[:] = False
        msg, inc = arrays
        live = np.flatnonzero(links.code >= 0)
        _, nr_pair, or_pair = np.intersect1d(links.code[live], old_code, return_indices=True)
        nr_pair = live[nr_pair]
        m = self.K - 1
        j = np.arange(m)
        nr = (nr_pair[:, None] * m + j).ravel()
        orow = (or_pair[:, None] * m + j).ravel()
        # slot 1 never sends, and a copy that has not sent holds a zero message
        held = ogi.sent[orow]
        eng.set_messages(g, 0, nr[held], np.take(msg, ogi.off[0] + orow[held], axis=1))
        stale = ~np.repeat(links.up, m)[nr]
        if stale.any():
            self._keep_received(eng, g, ogi, msg, inc, orow[stale], nr[stale])
        gi.sent[nr] = ogi.sent[orow]
        gi.active[nr] = ogi.active[orow]
        gi.silent[nr] = ogi.silent[orow]

    def _keep_received(
        self,
        eng: GBPEngine,
        g: int,
        ogi: GroupState,
        msg: Array,
        inc: Array,
        old: Array,
        new: Array,
    ) -> None:
        """Copies ``new`` of pairs group ``g`` keep what copies ``old`` of ``ogi`` last
        received (see :meth:`_received`): a down link uses it stale."""
        x, seen = self._received(g, ogi, msg, inc, old)
        eng.set_incoming(g, 1, new, x)
        eng.set_group_params(g, new, seen=seen)

    def _received(
        self, g: int, ogi: GroupState, msg: Array, inc: Array, rows: Array
    ) -> tuple[Array, Array]:
        """What copies ``rows`` of the previous pairs group ``ogi`` (group ``g``) last
        received: incoming messages ``(T + d, n)`` and views of the other robot ``(n, 4)``,
        those left for later at the last external pass (see ``_solve_gbp``) formed now from
        its snapshot (the twin's message has not changed since: only internal passes
        followed)."""
        x = np.take(inc, ogi.off[1] + rows, axis=1)
        seen = np.take(ogi.params["seen"], rows, axis=0)
        heard = self._heard.get(g)
        if heard is not None and heard["group"] is ogi:
            late = np.flatnonzero(heard["lazy"][rows])
            if late.size:
                r = rows[late]
                other = ogi.g.var[r, 1]  # variable ids are their class columns
                x[:, late] = np.take(heard["bel"], other, axis=1) - np.take(
                    msg, ogi.off[0] + ogi.g.echo[r, 1] // 2, axis=1
                )
            # every up link heard the other robot's mean at the last external pass
            up = np.flatnonzero(heard["up"][rows])
            if up.size:
                seen[up] = np.take(heard["mean"], ogi.g.var[rows[up], 1], axis=1).T
        return x, seen

    def copies(self, name: str = "inter_robot") -> int:
        """How many copies of the pairs term ``name`` the current engine holds (one per
        ordered pair of linked robots per horizon step; free slots not counted)."""
        if self.engine is None:
            return 0
        return int(_send(self.engine.group(name).g)[:, 0].sum())

    @property
    def inter_robot_copies(self) -> int:
        """:meth:`copies` of the inter-robot factor."""
        return self.copies("inter_robot")

    def received(self, name: str = "inter_robot") -> tuple[Array, Array]:
        """Per copy of the pairs term ``name`` in the current engine, what it last received:
        incoming messages ``(T + d, n)`` (packed precision rows, then information rows) and
        its view of the other robot ``(n, 4)``. A copy's link uses these while it is down."""
        eng = self.engine
        assert eng is not None
        g = eng.group_index(name)
        gi = eng.groups[g]
        cl = eng.classes[0]
        return self._received(g, gi, cl.msg, cl.inc, np.arange(gi.g.size))

    def _reset_anchors(self, eng: GBPEngine) -> None:
        """Pose anchors' potentials and messages at their new targets (a unary message
        needs no input: it is the potential)."""
        cl = eng.classes[0]
        pg = eng.groups[0]
        lam_p = 1.0 / self.cfg.planning.sigma_pose**2
        lam = np.zeros((4, 4, pg.g.size))
        lam[np.arange(4), np.arange(4)] = lam_p
        eng.load_potentials(0, lam, lam_p * eng.group_params(0)["target"].T)
        packed = np.where(cl.iu == cl.ju, lam_p, 0.0)  # lam_p I, packed
        B = pg.g.size
        msgs = np.concatenate(
            [np.repeat(packed[:, None], B, 1), lam_p * eng.group_params(0)["target"].T]
        )
        eng.set_messages(0, 0, np.arange(B), msgs)

    # -- one timestep ------------------------------------------------------------------
    def _solve_gbp(self, links: Links) -> Array:
        """Run the schedule on the batched engine; returns means ``(N, K, 4)``.

        In an external pass only the *candidate* copies of a pairs group update: for a
        term with a reach (the inter-robot factor's ``d_safe``), those whose robots are
        within it (checked here straight from the positions, with a hair of margin; the
        kind's own skip test then decides exactly) and those that still hold a non-zero
        message (which a skipped factor clears); for any other term every live copy.
        Every other copy is skipped and already sends zero, so it has nothing to do
        until the timestep's last external iteration, where every up link receives
        (its incoming message and its view of the other robot are brought up to date:
        what a link keeps while its radios are down). A non-candidate's reception is
        formed only if its link goes down (from a snapshot of that pass, see
        :meth:`_received`); an up copy sees the other robot's current mean.
        """
        eng, links = self._build(links)  # links: as laid out in the engine's slots
        self.engine = eng
        K = self.K
        cl = eng.classes[0]
        P = eng.groups[self._pair_g[0]].g.size if self._pair_g else 0
        down = ~np.repeat(links.up, K - 1)
        any_down = bool(down.any())
        refresh_map = None
        if any_down:
            refresh = np.ones(cl.target.size, dtype=bool)
            for g in self._pair_g:
                refresh[eng.groups[g].off[1] + np.flatnonzero(down)] = False
            refresh_map = {0: refresh}
        near = self._near(eng, links)
        self._heard = {}  # (set at the last external pass)
        internal, external = self.cfg.planning.passes()
        # internal passes: the pose anchors' messages are their (fixed) potentials, set
        # by the carry-over, so they have nothing to recompute; gbpplanner's external
        # passes update the robots' own factors too (external_updates = "all")
        pose_off = {0: np.zeros(eng.groups[0].g.size, bool)}
        every = self.cfg.planning.external_updates == "all"
        first_pair = 2 + len(self._own_g)
        none_int = (
            pose_off
            if every
            else {g: np.zeros(eng.groups[g].g.size, bool) for g in range(first_pair)}
        )
        none_ext = {**pose_off, **{g: np.zeros(P, bool) for g in self._pair_g}}
        delayed = self._delayed(eng)
        freeze = down if self.cfg.planning.down_link == "freeze" and any_down else None
        last_ext = int(np.flatnonzero(external)[-1]) if np.any(external) else -1
        first_ext = int(np.flatnonzero(external)[0]) if np.any(external) else -1
        for it, (run_i, run_e) in enumerate(zip(internal, external, strict=True)):
            if run_i:
                eng.iterate(update={**none_ext, **delayed()}, means=False)
            if not run_e:
                continue
            mean = cl.mean  # (read here: the means of the internal passes are solved now)
            own = {**none_int, **delayed()} if every else none_int
            if P == 0:
                sent = {g: eng.groups[g].sent.copy() for g in self._pair_g}
                eng.iterate(update={**own, **sent}, receive_all=True)
                continue
            cand = self._candidates(eng, mean, near, freeze, first=it == first_ext)
            last = it == last_ext
            if last:
                self._last_receptions(eng, cand, down, refresh_map)
            eng.iterate(
                update={**own, **cand},
                refresh=refresh_map,
                receive_all=last,
                means=False,
                keep_incoming=last,  # a copy reads what it received only once down
            )
        if delayed.passes:
            for r in self.robots:
                r.iterations += delayed.passes
        return cl.mean.T.reshape(len(self.robots), K, 4).copy()

    def _near(self, eng: GBPEngine, links: Links) -> dict[int, NearCopies]:
        """Per pairs group of a term with a reach, its copies' proximity test."""
        out = {}
        for g, term in zip(self._pair_g, self.model.pairs, strict=True):
            if term.reach is None:
                continue
            params = eng.group_params(g)
            reach2 = (params[term.reach] * (1.0 + 1e-9)) ** 2
            reach2[~np.repeat(links.code >= 0, self.K - 1)] = -1.0  # free slots: never near
            out[g] = NearCopies(
                len(self.robots), self.K, links.a, links.b, reach2, ~links.up, params["seen"]
            )
        return out

    def _candidates(
        self,
        eng: GBPEngine,
        mean: Array,
        near: dict[int, NearCopies],
        freeze: Array | None,
        first: bool = False,
    ) -> dict[int, Array]:
        """Per pairs group, the copies that update in this external pass at means ``mean``
        ``(4, V)`` (see :meth:`_solve_gbp`; ``first``: the timestep's first external
        pass, where a reach watch that no longer pays is checked again)."""
        out = {}
        for g in self._pair_g:
            gi = eng.groups[g]
            if g in near:
                cand = gi.sent.copy()
                cand[self._within(g, near[g], mean, first)] = True
            else:
                cand = _send(gi.g)[:, 0].copy()  # every live copy
            if freeze is not None:  # gbpplanner: a factor across a down link does not update
                cand &= ~freeze
            out[g] = cand
        return out

    def _within(self, g: int, near: NearCopies, mean: Array, first: bool) -> Array:
        """The copies of pairs group ``g`` within reach at ``mean`` ``(4, V)``: tested
        among the slots its :class:`ReachWatch` keeps awake (exactly the copies a test of
        every copy finds: see the watch's proof), the watch made or checked again here
        when there is none or (``first``) it no longer pays."""
        if not self.watch_reach or near.reach2.size < WATCH_MIN_COPIES:
            return near.within(mean)  # (the size of a slot table is fixed: so is this)
        watch = self._watch.get(g)
        if first and (watch is None or watch.stale()):
            self._watch.pop(g, None)
            if watch is not None and watch.useful < WATCH_USEFUL:  # it did not pay
                self._pause[g] = WATCH_PAUSE
            if self._pause.get(g, 0) > 0:  # the last check found most slots awake
                self._pause[g] -= 1
                return near.within(mean)
            watch = ReachWatch(near, mean)
            if 2 * watch.awake_at_check > watch.live:  # it would not pay: none for a while
                self._pause[g] = WATCH_PAUSE
            else:
                self._watch[g] = watch
            return near.within(mean)
        if watch is None:  # (a watch is made at a timestep's first external pass only)
            return near.within(mean)
        awake = watch.slots(near, mean)
        if 2 * awake.size > watch.live:  # most are awake: the plain test is cheaper
            return near.within(mean)
        watch.useful += 1
        return near.within(mean, awake)

    def _last_receptions(
        self, eng: GBPEngine, cand: dict[int, Array], down: Array, refresh_map: RefreshMap
    ) -> None:
        """Before the timestep's last external pass, in which every up link receives: a
        non-candidate copy's reception is used only if its link goes down, so it is left
        for then (:meth:`_received`) from a snapshot of the beliefs and means kept here,
        except where the twin is about to send (its message changes in this pass): those
        receive now."""
        cl = eng.classes[0]
        bel, mean = cl.bel.copy(), cl.mean.copy()
        for g in self._pair_g:
            gi = eng.groups[g]
            twin = _echo(gi.g)[:, 1] // 2  # the copy whose message forms a copy's incoming one
            lazy = ~cand[g] & ~down & _send(gi.g)[:, 0]  # (free slots hear nothing)
            eager = lazy & cand[g][twin]
            if eager.any():
                eng.refresh_incoming(g, np.flatnonzero(eager), refresh_map)
                lazy &= ~eager
            self._heard[g] = {
                "group": gi,
                "bel": bel,
                "mean": mean,
                "lazy": lazy,
                "up": ~down & _send(gi.g)[:, 0],  # the live copies that heard
            }

    def _delayed(self, eng: GBPEngine) -> _Delay:
        """Before each internal pass, the update masks of the delayed terms' groups with
        the rows of robots younger than their ``delay`` (internal iterations) off, and the
        pass counted for every robot (:attr:`_Delay.passes`: :meth:`_solve_gbp` adds them
        to the robots' ``iterations`` at the end of the timestep)."""
        terms = [
            (g, t.delay, len(variables(t.on, self.K)))
            for g, t in zip(self._own_g, self.model.own, strict=True)
            if t.delay is not None
        ]
        if not terms:
            return _Delay(lambda passes: {}, count=False)
        age = np.array([r.iterations for r in self.robots], dtype=np.int64)

        def masks(passes: int) -> dict[int, Array]:
            out = {}
            for g, delay, per in terms:
                youngest = int(age.min(initial=delay))
                if youngest + passes >= delay:  # (no robot is young any more)
                    continue
                young = age + passes < delay
                if young.any():
                    out[g] = np.repeat(~young, per)
            return out

        return _Delay(masks, count=True)


class _Delay:
    """The delayed terms' masks before each internal pass, counting the passes."""

    def __init__(self, masks: Callable[[int], dict[int, Array]], count: bool) -> None:
        self._masks = masks
        self._count = count
        self.passes = 0

    def __call__(self) -> dict[int, Array]:
        out = self._masks(self.passes)
        if self._count:
            self.passes += 1
        return out
