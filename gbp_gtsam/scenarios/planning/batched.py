"""The batched GBP engine of a team's horizon graphs, kept and edited across timesteps.

The planner's solve (scenario → robots → links → **engine** → means → motion → record).
Every robot owns ``K`` horizon variables and its internal factors (two pose anchors,
``K-1`` dynamics factors, optionally ``K-2`` obstacle and tracking factors). For every pair
of robots within ``r_comms`` and every ``k = 1..K-1``, each robot owns a *directed copy*
of the inter-robot factor ``(own_k, other_k)`` that only sends to its own variable; the
message it receives from ``other_k`` is the other robot's belief minus the message of the
twin copy, so the batch is exactly BP on the joint graph (one factor per pair per k). A
link whose radios are not both on keeps its stale incoming message and its stale view of
the other robot's mean (the linearisation point, :class:`~gbp_gtsam.factors.SeenInterRobot`).

All robots' factors run in one :class:`~gbp_gtsam.solvers.GBPEngine`, kept while the
robots are the same: each timestep the anchors move and the inter-robot copies of pairs
that came or went are redefined in their slots (a slot table with spare free slots); a
spawn or despawn builds a new engine and carries surviving factors' messages over by
factor identity. :meth:`TeamEngine.solve` runs one timestep's schedule (internal and
external passes) on it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gbp_gtsam.factors import TrackingFactor
from gbp_gtsam.scenarios.planning.config import PlannerConfig
from gbp_gtsam.scenarios.planning.kinds import PlanningKinds
from gbp_gtsam.scenarios.planning.links import Links
from gbp_gtsam.scenarios.planning.robots import Robot
from gbp_gtsam.solvers.engine import EngineOptions, GBPEngine, noise_levels
from gbp_gtsam.solvers.graph import FactorGroup, Variables

Array = np.ndarray


class TeamEngine:
    """The planner's batched engine over all robots (see the module docstring).

    Args:
        config: the planner's parameters.
        kinds: the factor kinds (:class:`PlanningKinds`).
        dts: ``(K-1,)`` s, the gaps between the horizon variables.

    Attributes:
        engine: the current :class:`GBPEngine` (None before the first solve).
        tracking: the tracking factor of the current engine (mode ``pt``), or None.
    """

    def __init__(self, config: PlannerConfig, kinds: PlanningKinds, dts: Array) -> None:
        self.cfg = config
        self.kinds = kinds
        self.dts = dts
        self.K = int(dts.size) + 1
        self.robots: Sequence[Robot] = []  # the robots of the current solve, slot order
        self.engine: GBPEngine | None = None
        self.tracking: TrackingFactor | None = None
        self._carry: dict | None = None
        self._heard: dict | None = None  # receptions left for later (see _solve_gbp)
        self._engine_rng = np.random.default_rng(0)  # unused: the planner's engine has no dropout
        self._dyn_block = self._dynamics_block()
        self._options = EngineOptions(
            damping=config.planning.damping,
            relinearize="always",
            rank_tolerance=config.planning.rank_tolerance,
        )

    def solve(self, robots: Sequence[Robot], links: Links) -> Array:
        """One timestep's GBP for ``robots`` (slot order, their ``mean`` the start) linked
        by ``links``; returns the means ``(N, K, 4)``. New robots' ``mean`` is set to their
        warm start (see :meth:`_warm_start`); every robot's ``iterations`` is counted."""
        self.robots = robots
        return self._solve_gbp(links)

    def segments(self) -> Array | None:
        """The tracking factors' segments ``(N, K-2)`` the last solve ended with (mode
        ``pt``), or None."""
        if self.cfg.run.mode != "pt" or self.engine is None or self.K <= 2:
            return None
        seg = self.engine.group_params("tracking")["segment"]
        return np.asarray(seg).reshape(len(self.robots), self.K - 2)

    def _dynamics_block(self) -> tuple[Array, Array, list[Array]]:
        """One robot's dynamics potentials ``(8, 8, K-1)`` (and their noise levels): the
        factors are linear and ``dt`` is fixed, so they are the same every timestep."""
        K = self.K
        if K < 2:
            return np.zeros((8, 8, 0)), np.zeros((8, 0)), [np.zeros(0), np.zeros(0)]
        zero = np.zeros((K - 1, 4))
        lin = self.kinds.dynamics.linearize((zero, zero), {"dt": self.dts})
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

    def _build(self, links: Links) -> tuple[GBPEngine, Links]:
        """The engine for the current robots and links, messages carried over, and the
        links as laid out in its inter-robot group (see :meth:`_slots`).

        While the robots are the same (no spawn, no despawn) the previous engine is
        kept: its anchors move, and the inter-robot copies of pairs that came or went
        are redefined in place (every other copy keeps its messages where they are).
        Otherwise a new engine is built and every surviving factor's messages are
        copied over.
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
        table = self._refit(old["engine"], links, means) if same else None
        if table is not None:
            eng = old["engine"]
        else:
            table = self._slots(links)
            inter = self._inter_group(table, means)
            if same:  # the same robots: only the inter-robot group is rebuilt
                eng = old["engine"]
                old_gs, arrays = eng.replace_group(len(eng.groups) - 1, inter)
                self._carry_links(eng, table, old_gs, arrays[0], old["table"].code)
            else:
                eng = self._new_engine(means, targets, inter)
                self._carry_robots(eng, rid)
                if self.cfg.planning.warm_start:
                    self._warm_start(eng, rid)
                gi = eng.groups[-1]
                gi.sent[:] = False  # new copies hold no message yet and start silent
                gi.active[:] = False
                if old is not None:
                    o = old["engine"]
                    arrays = (o.classes[0].msg, o.classes[0].inc)
                    self._carry_links(eng, table, o.groups[-1], arrays, old["table"].code)
        edited = None
        if same:
            eng.set_means(np.arange(N * K), means)
            eng.set_group_params("pose", target=targets)
            edited = [0, len(eng.groups) - 1]  # the anchors' and the inter-robot messages
        # a copy whose link is down sees the other robot where it last heard of it
        eng.set_group_params("inter_robot", stale=np.repeat(~table.up, K - 1))
        self._reset_anchors(eng)
        eng.refresh_beliefs(means=False, groups=edited)
        self._carry = {"engine": eng, "rid": rid, "table": table}
        return eng, table

    def _slots(self, links: Links) -> Links:
        """A fresh slot table for ``links``: one slot per ordered pair, then spare free
        slots (code -1, link up, its own twin) for pairs that come later."""
        P = links.a.size
        spare = P // 8 + 8
        free = np.arange(P, P + spare)
        z = np.zeros(spare, dtype=np.int64)
        return Links(
            np.concatenate([links.a, z]),
            np.concatenate([links.b, z]),
            np.concatenate([links.code, z - 1]),
            np.concatenate([links.twin, free]),
            np.concatenate([links.up, np.ones(spare, bool)]),
        )

    def _slot_rows(self, table: Links, slots: Array, means: Array) -> dict:
        """The inter-robot copies of ``slots`` of ``table``: their rows and definitions
        (a free slot's copies send nothing and echo themselves)."""
        K = self.K
        m = K - 1
        ks = np.arange(1, K)
        alive = np.repeat(table.code[slots] >= 0, m)
        rows = (slots[:, None] * m + ks - 1).ravel()
        var = np.stack(
            [table.a[slots, None] * K + ks, table.b[slots, None] * K + ks], axis=-1
        ).reshape(-1, 2)
        twin_rows = (table.twin[slots, None] * m + ks - 1).ravel()
        echo = np.stack([rows * 2, np.where(alive, twin_rows * 2, rows * 2 + 1)], axis=-1)
        send = np.zeros((rows.size, 2), dtype=bool)
        send[:, 0] = alive
        radii = np.array([r.radius for r in self.robots])
        d_safe = self.kinds.inter.safety_distance(
            radii[table.a[slots]], radii[table.b[slots]], self.cfg.planning.safety_multiplier
        )
        return {
            "rows": rows,
            "var": var,
            "send": send,
            "echo": echo,
            "params": {
                "d_safe": np.repeat(d_safe, m),
                "stale": np.zeros(rows.size, dtype=bool),
                "seen": np.take(means, var[:, 1], 0),
            },
        }

    def _refit(self, eng: GBPEngine, links: Links, means: Array) -> Links | None:
        """Fit ``links`` into the kept engine's slots: pairs that stay keep theirs, pairs
        that went free theirs, new pairs take free ones. Returns the new table, or None
        when the free slots do not suffice (or far outnumber the pairs: time to compact)."""
        old = self._carry["table"]
        n_slots = old.code.size
        alive = old.code >= 0
        order = np.argsort(old.code)
        sc = old.code[order]
        pos = np.minimum(np.searchsorted(sc, links.code), n_slots - 1)
        found = sc[pos] == links.code if n_slots else np.zeros(links.code.size, bool)
        slot = np.where(found, order[pos], -1) if n_slots else np.full(links.code.size, -1)
        gone = alive.copy()
        gone[slot[found]] = False  # alive slots of pairs that are no longer linked
        free = np.flatnonzero(~alive | gone)
        new = np.flatnonzero(~found)
        if new.size > free.size or free.size - new.size > max(64, links.a.size):
            return None
        slot[new] = free[: new.size]
        code = np.full(n_slots, -1, dtype=np.int64)
        code[slot] = links.code
        a, b = old.a.copy(), old.b.copy()
        a[slot], b[slot] = links.a, links.b
        twin = np.arange(n_slots)
        twin[slot] = slot[links.twin]
        up = np.ones(n_slots, dtype=bool)
        up[slot] = links.up
        table = Links(a, b, code, twin, up)
        gi = eng.groups[-1]
        # a kept copy whose link is now down uses what it heard last (formed now where
        # that was left for later at the last external pass)
        m = self.K - 1
        stale = slot[np.flatnonzero(found & ~links.up)]
        if stale.size:
            rows = (stale[:, None] * m + np.arange(m)).ravel()
            cl = eng.classes[0]
            self._keep_received(eng, gi, cl.msg, cl.inc, rows, rows)
        redo = np.concatenate([np.flatnonzero(gone), slot[new]])
        if redo.size:
            d = self._slot_rows(table, redo, means)
            ir = len(eng.groups) - 1
            eng.set_group_rows(ir, d["rows"], d["var"], d["send"], d["echo"], d["params"])
        return table

    def _inter_group(self, table: Links, means: Array) -> FactorGroup:
        """The inter-robot copies of a slot table (pair-major: copy ``p * (K-1) + k - 1``
        of slot ``p``)."""
        d = self._slot_rows(table, np.arange(table.code.size), means)
        return FactorGroup(
            "inter_robot",
            (4, 4),
            d["var"],
            kind=self.kinds.seen,
            params=d["params"],
            send=d["send"],
            echo=d["echo"],
            damping=self.cfg.planning.inter_robot_damping,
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
                kind=self.kinds.pose,
                params={"target": targets},
            ),
            FactorGroup(
                "dynamics",
                (4, 4),
                np.stack([base + np.arange(K - 1), base + np.arange(1, K)], axis=-1).reshape(-1, 2),
                kind=self.kinds.dynamics,
                params={"dt": np.tile(self.dts, n)},
            ),
        ]

    def _new_engine(self, means: Array, targets: Array, inter: FactorGroup) -> GBPEngine:
        """A fresh engine: variables, the robots' own groups, then ``inter`` (last)."""
        K, N = self.K, len(self.robots)
        V = N * K
        variables = Variables(np.arange(V, dtype=np.int64), np.full(V, 4), np.ones(V, bool), means)
        base = np.arange(N)[:, None] * K
        groups = self._chain_groups(N, targets)
        if self.kinds.obstacle is not None:
            groups.append(
                FactorGroup(
                    "obstacle",
                    (4,),
                    (base + np.arange(1, K - 1)).reshape(-1, 1),
                    kind=self.kinds.obstacle,
                    params={},
                    damping=self.cfg.planning.obstacle_damping,
                )
            )
        if self.cfg.run.mode == "pt" and K > 2:
            tracking = self.cfg.tracking_factor([r.path for r in self.robots])
            self.tracking = tracking
            groups.append(
                FactorGroup(
                    "tracking",
                    (4,),
                    (base + np.arange(1, K - 1)).reshape(-1, 1),
                    kind=tracking,
                    params={
                        "path": np.repeat(np.arange(N), K - 2),
                        "segment": np.concatenate([r.segments[1 : K - 1] for r in self.robots]),
                    },
                )
            )
        groups.append(inter)
        eng = GBPEngine(variables, groups, self._options, rng=self._engine_rng)
        self._load_linear(eng, N)
        return eng

    def _carry_robots(self, eng: GBPEngine, rid: Array) -> None:
        """Copy the robots' own factors' messages (all but the anchors, reset later)
        from the previous engine, for robots present in both."""
        if self._carry is None:
            return
        o = self._carry["engine"]
        ir = len(eng.groups) - 1
        _, new_slot, old_slot = np.intersect1d(rid, self._carry["rid"], return_indices=True)
        for g in range(1, ir):  # the groups between the anchors and the inter-robot copies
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
        GBP on that tree give its exact marginals. Those dynamics messages and means
        are loaded for the new robots; every other factor starts as before.
        """
        if self.K < 2:
            return
        known = self._carry["rid"] if self._carry is not None else np.zeros(0, np.int64)
        new = np.flatnonzero(~np.isin(rid, known))
        if new.size == 0:
            return
        K, n = self.K, new.size
        V = n * K
        var = (new[:, None] * K + np.arange(K)).ravel()
        start = np.ascontiguousarray(eng.classes[0].mean[:, var].T)
        targets = eng.group_params("pose")["target"].reshape(-1, 2, 4)[new].reshape(2 * n, 4)
        chain = GBPEngine(
            Variables(np.arange(V, dtype=np.int64), np.full(V, 4), np.ones(V, bool), start),
            self._chain_groups(n, targets),
            self._options,
            rng=self._engine_rng,
        )
        self._load_linear(chain, n)
        self._reset_anchors(chain)
        chain.refresh_beliefs(means=False)
        for _ in range(K - 1):  # the chain's diameter: exact on a tree
            chain.iterate(means=False)
        rows = (new[:, None] * (K - 1) + np.arange(K - 1)).ravel()
        for s in (0, 1):
            eng.set_messages(1, s, rows, chain.messages(1, s))
        mean = chain.classes[0].mean
        eng.set_means(var, mean.T)
        for j, slot in enumerate(new):
            self.robots[slot].mean = np.ascontiguousarray(mean[:, j * K : (j + 1) * K].T)

    def _carry_links(
        self,
        eng: GBPEngine,
        links: Links,
        ogi: object,
        arrays: tuple[Array, Array],
        old_code: Array,
    ) -> None:
        """Copy the surviving inter-robot copies' state from the previous group ``ogi``
        (its class arrays ``(msg, inc)``): messages of copies that hold one, incoming
        messages of copies whose link is now down (an up copy receives before it sends),
        the stale views, and which copies are silent (all new copies are)."""
        gi = eng.groups[-1]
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
        eng.set_messages(-1, 0, nr[held], np.take(msg, ogi.off[0] + orow[held], axis=1))
        stale = ~np.repeat(links.up, m)[nr]
        if stale.any():
            self._keep_received(eng, ogi, msg, inc, orow[stale], nr[stale])
        gi.sent[nr] = ogi.sent[orow]
        gi.active[nr] = ogi.active[orow]
        gi.silent[nr] = ogi.silent[orow]

    def _keep_received(
        self, eng: GBPEngine, ogi: object, msg: Array, inc: Array, old: Array, new: Array
    ) -> None:
        """Copies ``new`` of the engine's inter-robot group keep what copies ``old`` of
        ``ogi`` last received (see :meth:`_received`): a down link uses it stale."""
        x, seen = self._received(ogi, msg, inc, old)
        eng.set_incoming("inter_robot", 1, new, x)
        eng.set_group_params("inter_robot", new, seen=seen)

    def _received(self, ogi: object, msg: Array, inc: Array, rows: Array) -> tuple[Array, Array]:
        """What copies ``rows`` of the previous inter-robot group ``ogi`` last received:
        incoming messages ``(T + d, n)`` and views of the other robot ``(n, 4)``, those
        left for later at the last external pass (see ``_solve_gbp``) formed now from
        its snapshot (the twin's message has not changed since: only internal passes
        followed)."""
        x = np.take(inc, ogi.off[1] + rows, axis=1)
        seen = np.take(ogi.params["seen"], rows, axis=0)
        heard = self._heard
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

    @property
    def inter_robot_copies(self) -> int:
        """How many inter-robot factor copies the current engine holds (one per ordered
        pair of linked robots per horizon step; free slots not counted)."""
        if self.engine is None:
            return 0
        return int(self.engine.groups[-1].g.send[:, 0].sum())

    def received(self) -> tuple[Array, Array]:
        """Per inter-robot copy of the current engine, what it last received: incoming
        messages ``(T + d, n)`` (packed precision rows, then information rows) and its
        view of the other robot ``(n, 4)``. A copy's link uses these while it is down."""
        eng = self.engine
        gi = eng.groups[-1]
        cl = eng.classes[0]
        return self._received(gi, cl.msg, cl.inc, np.arange(gi.g.size))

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

        In an external pass only the *candidate* inter-robot copies update: those
        whose robots are within ``d_safe`` (checked here straight from the positions,
        with a hair of margin; the kind's own skip test then decides exactly) and
        those that still hold a non-zero message (which a skipped factor clears).
        Every other copy is skipped and already sends zero, so it has nothing to do
        until the timestep's last external iteration, where every up link receives
        (its incoming message and its view of the other robot are brought up to date:
        what a link keeps while its radios are down). A non-candidate's reception is
        formed only if its link goes down (from a snapshot of that pass, see
        :meth:`_received`); an up copy sees the other robot's current mean.
        """
        eng, links = self._build(links)  # links: as laid out in the engine's slots
        self.engine = eng
        ir = len(eng.groups) - 1
        gi = eng.groups[ir]
        P = gi.g.size
        cl = eng.classes[0]
        down = ~np.repeat(links.up, self.K - 1)
        any_down = bool(down.any())
        refresh_map = None
        if any_down:
            refresh = np.ones(cl.target.size, dtype=bool)
            refresh[gi.off[1] + np.flatnonzero(down)] = False
            refresh_map = {0: refresh}
        seen = eng.group_params(ir)["seen"]
        twin = gi.g.echo[:, 1] // 2  # the copy whose message forms a copy's incoming one
        self._heard = None  # (set at the last external pass)
        reach2 = (eng.group_params(ir)["d_safe"] * (1.0 + 1e-9)) ** 2
        reach2[~np.repeat(links.code >= 0, self.K - 1)] = -1.0  # free slots: never near
        near = NearCopies(len(self.robots), self.K, links.a, links.b, reach2, ~links.up, seen)
        cfg = self.cfg
        internal, external = cfg.planning.passes()
        # internal passes: the pose anchors' messages are their (fixed) potentials, set
        # by the carry-over, so they have nothing to recompute; gbpplanner's external
        # passes update the robots' own factors too (external_updates = "all")
        pose_off = {0: np.zeros(eng.groups[0].g.size, bool)}
        every = self.cfg.planning.external_updates == "all"
        none_int = (
            pose_off if every else {g: np.zeros(eng.groups[g].g.size, bool) for g in range(ir)}
        )
        none_ext = {**pose_off, ir: np.zeros(P, bool)}
        delayed = self._tracking_delayed(eng)
        freeze = down if self.cfg.planning.down_link == "freeze" and any_down else None
        last_ext = int(np.flatnonzero(external)[-1]) if np.any(external) else -1
        for it, (run_i, run_e) in enumerate(zip(internal, external, strict=True)):
            if run_i:
                eng.iterate(update={**none_ext, **delayed()}, means=False)
            if not run_e:
                continue
            mean = cl.mean
            own = {**none_int, **delayed()} if every else none_int
            if P == 0:
                eng.iterate(update={**own, ir: gi.sent.copy()}, receive_all=True)
                continue
            cand = gi.sent.copy()
            cand[near.within(mean)] = True
            if freeze is not None:  # gbpplanner: a factor across a down link does not update
                cand &= ~freeze
            last = it == last_ext
            if last:
                self._heard = self._last_receptions(eng, cand, down, twin, refresh_map)
            eng.iterate(
                update={**own, ir: cand},
                refresh=refresh_map,
                receive_all=last,
                means=False,
                keep_incoming=last,  # a copy reads what it received only once down
            )
        if delayed.passes:
            for r in self.robots:
                r.iterations += delayed.passes
        return cl.mean.T.reshape(len(self.robots), self.K, 4).copy()

    def _last_receptions(
        self, eng: GBPEngine, cand: Array, down: Array, twin: Array, refresh_map: dict | None
    ) -> dict:
        """Before the timestep's last external pass, in which every up link receives: a
        non-candidate copy's reception is used only if its link goes down, so it is left
        for then (:meth:`_received`) from a snapshot of the beliefs and means returned
        here, except where the twin is about to send (its message changes in this pass):
        those receive now."""
        ir = len(eng.groups) - 1
        gi = eng.groups[ir]
        cl = eng.classes[0]
        lazy = ~cand & ~down & gi.g.send[:, 0]  # (free slots hear nothing)
        eager = lazy & cand[twin]
        if eager.any():
            eng.refresh_incoming(ir, np.flatnonzero(eager), refresh_map)
            lazy &= ~eager
        return {
            "group": gi,
            "bel": cl.bel.copy(),
            "mean": cl.mean.copy(),
            "lazy": lazy,
            "up": ~down & gi.g.send[:, 0],  # the live copies that heard
        }

    def _tracking_delayed(self, eng: GBPEngine):
        """A callable giving, before each internal pass, the tracking group's update mask
        with the rows of robots younger than ``tracking_delay`` internal iterations off
        (``{}`` when none is), and counting the pass for every robot (its ``passes``
        attribute: :meth:`_solve_gbp` adds them to the robots' ``iterations`` at the
        end of the timestep)."""
        if self.cfg.run.mode != "pt" or self.K <= 2:
            return _NoDelay()
        ti = eng.group_index("tracking")
        age = np.array([r.iterations for r in self.robots], dtype=np.int64)
        delay = self.cfg.tracking.tracking_delay
        per = self.K - 2
        youngest = int(age.min(initial=delay))

        def mask() -> dict:
            passes = mask.passes  # type: ignore[attr-defined]
            mask.passes = passes + 1  # type: ignore[attr-defined]
            if youngest + passes >= delay:  # (no robot is young any more)
                return {}
            young = age + passes < delay
            if not young.any():
                return {}
            return {ti: np.repeat(~young, per)}

        mask.passes = 0  # type: ignore[attr-defined]
        return mask


class _NoDelay:
    """No tracking factors to delay: an empty mask, no passes counted."""

    passes = 0

    def __call__(self) -> dict:
        return {}


class NearCopies:
    """The inter-robot copies within reach (``d_safe`` with a hair of margin) at given means.

    Copies are stored pair-major (copy ``p * m + k - 1`` pairs variable ``k`` of robots
    ``la[p]`` and ``lb[p]``), so the test gathers whole robot rows (``np.take`` along
    the robot axis is ~5x faster than a gather per copy). A down link's other end is
    where it was last heard of (``seen``), fixed for the timestep.
    """

    def __init__(
        self, N: int, K: int, la: Array, lb: Array, reach2: Array, down: Array, seen: Array
    ) -> None:
        self.N, self.K, self.la, self.lb = N, K, la, lb
        m = K - 1
        self.reach2 = reach2.reshape(la.size, m)
        self.down = np.flatnonzero(down)  # pairs whose link is down
        self.seen_xy = seen.reshape(la.size, m, 4)[self.down, :, :2].transpose(2, 0, 1).copy()

    def within(self, mean: Array) -> Array:
        """Indices of the copies within reach at ``mean`` ``(4, V)``."""
        X = mean[0].reshape(self.N, self.K)[:, 1:]
        Y = mean[1].reshape(self.N, self.K)[:, 1:]
        dx = np.take(X, self.la, 0)
        dy = np.take(Y, self.la, 0)
        if self.down.size:  # the other end where it was heard of (rows of a down pair)
            bx, by = np.take(X, self.lb, 0), np.take(Y, self.lb, 0)
            bx[self.down], by[self.down] = self.seen_xy[0], self.seen_xy[1]
            dx -= bx
            dy -= by
        else:
            dx -= np.take(X, self.lb, 0)
            dy -= np.take(Y, self.lb, 0)
        dx *= dx
        dy *= dy
        dx += dy
        return np.flatnonzero(dx < self.reach2)
