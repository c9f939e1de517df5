"""The batched GBP message-passing engine over stacked factor groups.

Layout: every batch is stored with the batch axis *last* (see
:mod:`gbp_gtsam.gaussian`). Variables are grouped by tangent dimension into
*classes*; each class owns the beliefs of its variables and every message that
flows into them:

* ``msg``: factor → variable messages, one per (factor, slot);
* ``inc``: the variable → factor messages each factor last received (kept when
  a factor does not refresh them, e.g. a robot whose radio is off).

One iteration (synchronous flooding, or only the factors a schedule names):
variable → factor messages are refreshed as belief minus the echo message,
factors are relinearised as the policy says, every updated factor computes its
outgoing messages by Schur complement (batched over the factors of a group),
and beliefs are summed back by scatter-add.

Vector variables use absolute coordinates; manifold variables (Pose2, Rot3, ...)
use tangent coordinates at an origin that is moved to the current mean before
every iteration (messages are shifted accordingly). The origins of Rot2, Pose2,
Rot3 and Pose3 variables are batched numpy arrays (:mod:`gbp_gtsam.lie`), which
factor kinds read directly; other manifold types keep a ``gtsam.Values``.
"""

from __future__ import annotations

import functools
import weakref
from collections.abc import Mapping
from dataclasses import dataclass

import gtsam
import numpy as np

from gbp_gtsam import lie
from gbp_gtsam.gaussian import (
    PIVOT_TOL,
    RANK_TOL,
    chol_inverse,
    matvec,
    newton_step_packed,
    schur_message,
    schur_rows,
    schur_rows_rank1,
    schur_rows_rank1_support,
    tri_index,
)
from gbp_gtsam.solvers.graph import FactorGroup, Variables, _subset, key_name

Array = np.ndarray


class GBPDivergenceError(FloatingPointError):
    """The GBP means went non-finite; ``partial`` holds the last finite state (set by
    :func:`~gbp_gtsam.solvers.solve_gbp`) and ``keys`` the GTSAM keys of the variables
    concerned."""

    def __init__(
        self, message: str, partial: object = None, keys: tuple[int, ...] = ()
    ) -> None:
        super().__init__(message)
        self.partial = partial
        self.keys = tuple(int(k) for k in keys)


@dataclass
class _Class:
    """Variables of one tangent dimension ``d`` and the messages into them.

    Precisions are symmetric and stored *packed*: the ``T = d (d + 1) / 2``
    upper-triangle entries (:func:`gbp_gtsam.gaussian.tri_index` order), ``(T, n)``;
    ``lam[full]`` is the ``(d, d, n)`` matrix. Beliefs, messages and incoming messages
    are each one ``(T + d, n)`` array (``bel``, ``msg``, ``inc``: precision rows, then
    information rows) so that a gather or a sum moves both at once; ``*_lam`` and
    ``*_eta`` are views of its two parts (set with :meth:`set_bel`).
    """

    d: int
    var: Array  # (V_c,) global variable ids
    _mean: Array  # (d, V_c), see ``mean``
    bel_lam: Array  # (T, V_c) packed
    bel_eta: Array  # (d, V_c)
    target: Array  # (N_c,) local variable index of each message
    echo: Array  # (N_c,) message subtracted to form the variable -> factor message
    msg_lam: Array  # (T, N_c) packed
    msg_eta: Array  # (d, N_c)
    inc_lam: Array  # (T, N_c) packed
    inc_eta: Array  # (d, N_c)
    deficient: Array  # (V_c,) bool: belief singular at the last update
    echo_is_self: bool = True  # every echo is the message's own index
    iu: Array | None = None  # (T,) row of each packed entry
    ju: Array | None = None  # (T,) column of each packed entry
    full: Array | None = None  # (d, d) packed index of each full entry
    bel: Array | None = None  # (T + d, V_c): bel_lam over bel_eta
    msg: Array | None = None  # (T + d, N_c): msg_lam over msg_eta
    inc: Array | None = None  # (T + d, N_c): inc_lam over inc_eta
    #: per group with a slot in this class, its messages summed per variable
    #: ``(T + d, V_c)`` (``(0, V_c)``: none), or None when stale (see
    #: ``GBPEngine._update_beliefs``)
    part: dict | None = None
    #: a group's sum was replaced by a fresh one: the beliefs are to be re-summed
    dirty: bool = False
    #: (V_c,) bool: beliefs changed since the means were last solved (see ``mean``)
    pending: Array | None = None
    #: ``(weakref to the engine, class index)``: who solves the pending means
    resolve: tuple | None = None
    #: local indices of the class's manifold variables (re-centred each iteration)
    man: Array | None = None

    @property
    def mean(self) -> Array:
        """Means ``(d, V_c)``, solved first where beliefs changed since the last solve."""
        if self.pending is not None and self.resolve is not None and self.pending.any():
            engine = self.resolve[0]()
            if engine is not None:
                engine._solve_means(self.resolve[1])
        return self._mean

    @mean.setter
    def mean(self, value: Array) -> None:
        self._mean = value

    def set_bel(self, bel: Array) -> None:
        """Replace the beliefs by ``bel`` ``(T + d, V_c)``."""
        T = self.iu.size
        self.bel, self.bel_lam, self.bel_eta = bel, bel[:T], bel[T:]

    def unpack(self, lam: Array) -> Array:
        """``(T, n)`` packed → ``(d, d, n)`` full symmetric matrices."""
        return lam[self.full]


class _GroupState:
    """A factor group plus its potentials and where its messages live."""

    def __init__(self, group: FactorGroup, cls_of_dim: dict[int, int], offsets: list[int]):
        self.g = group
        self.cls = [cls_of_dim[d] for d in group.dims]
        self.off = offsets
        self.D = int(sum(group.dims))
        starts = np.cumsum((0, *group.dims))
        self.slot_idx = [np.arange(starts[s], starts[s + 1]) for s in range(len(group.dims))]
        B = group.size
        self.active = np.ones(B, dtype=bool)
        # per slot, the cancellation-noise level of its messages (see _clean)
        self.noise = [np.zeros(B) for _ in group.dims]
        # binary kinds with a scalar residual: potentials are rank 1, P = v v^T
        kind = group.kind
        self.rank1 = len(group.dims) == 2 and kind is not None and kind.residual_dim == 1
        if not self.rank1:
            self.vec = None
        # rank-1 potentials are kept as v only (v vᵀ is formed where needed)
        self._lam = None if self.rank1 else np.zeros((self.D, self.D, B))
        #: a linear binary group's potentials ``(P, q)`` with the slots swapped, stacked
        #: before the potentials themselves, and the noise levels in the same order
        #: (see ``GBPEngine._pair_messages``)
        self.pair_P: tuple[Array, Array, Array] | None = None
        self.linearised = np.zeros(B, dtype=bool)
        #: per slot: is every echo the message's own index (set by the engine)
        self.echo_self: list[bool] = []
        #: per slot ``(targets, echo slot, echo row, echo is own)``, set by the engine
        self.layout: list | None = None
        #: per slot, its targets as regular blocks ``(start, n1, n2, stride)`` (variable
        #: ``start + stride i + k`` for row ``i n2 + k``: e.g. chains) or None
        self.blocks: list = [None] * len(group.dims)
        #: per slot: does any factor ever send to it
        self.sends = [bool(group.send[:, s].any()) for s in range(len(group.dims))]
        #: message damping of this group (set by the engine from its options)
        self.damping = 0.0
        #: per factor, how many updates in a row it has been silent (skipped) while its
        #: damped message decays (see ``GBPEngine._decays``)
        self.silent = np.zeros(B, dtype=np.int64)
        #: per slot: are its variables distinct (its messages sum by assignment)
        self.unique_slot = [
            bool(B == 0 or np.bincount(group.var[:, s]).max() <= 1) for s in range(len(group.dims))
        ]
        # whether the stored outgoing messages may be non-zero (a skipped factor sends 0)
        self.sent = np.ones(B, dtype=bool)
        # per slot: is its incoming message used (does any *other* slot ever send)?
        a = len(group.dims)
        self.needs_inc = [a == 1 or any(self.sends[:s] + self.sends[s + 1 :]) for s in range(a)]

    def __getattr__(self, name: str) -> Array:
        # allocated on first use (a fused rank-1 group under "always" never uses them):
        # information vectors ``pot_eta``, rank-1 rows ``vec`` and linearisation
        # points ``lin_mean``, all ``(D, B)``
        if name in ("pot_eta", "vec", "lin_mean"):
            value = np.zeros((self.D, self.g.size))
            setattr(self, name, value)
            return value
        raise AttributeError(name)

    @property
    def pot_lam(self) -> Array:
        """Potentials' precisions ``(D, D, B)`` (for a rank-1 group, formed from ``vec``)."""
        if self._lam is None:
            return self.vec[:, None, :] * self.vec[None, :, :]
        return self._lam

    def full_potentials(self) -> Array:
        """Stop keeping the potentials as rank 1: the stored ``(D, D, B)`` precisions."""
        if self._lam is None:
            self._lam = self.pot_lam
            self.rank1 = False
        return self._lam


@dataclass(frozen=True)
class EngineOptions:
    """Knobs of the engine (see :class:`gbp_gtsam.solvers.GBPConfig` for meanings)."""

    damping: float = 0.0
    dropout: float = 0.0
    relinearize: str = "always"
    relinearize_threshold: float = 0.1
    pivot_tolerance: float = PIVOT_TOL
    rank_tolerance: float = RANK_TOL


class GBPEngine:
    """Batched GBP over :class:`Variables` and :class:`FactorGroup` s."""

    def __init__(
        self,
        variables: Variables,
        groups: list[FactorGroup],
        options: EngineOptions | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.vars = variables
        self.opt = options or EngineOptions()
        if self.opt.relinearize not in ("always", "threshold", "never"):
            raise ValueError(
                f"relinearize={self.opt.relinearize!r}; expected 'always', 'threshold' or 'never'"
            )
        if not 0.0 <= self.opt.damping < 1.0:
            raise ValueError(f"damping={self.opt.damping}; expected 0 <= damping < 1")
        if not 0.0 <= self.opt.dropout < 1.0:
            raise ValueError(f"dropout={self.opt.dropout}; expected 0 <= dropout < 1")
        self.rng = rng if rng is not None else np.random.default_rng(0)
        dims = variables.dims
        self.classes: list[_Class] = []
        cls_of_dim: dict[int, int] = {}
        self.loc = np.zeros(len(dims), dtype=np.int64)
        self.cls_of_var = np.zeros(len(dims), dtype=np.int64)
        start = variables.start
        for d in np.unique(np.asarray(dims, dtype=np.int64)).tolist():
            ids = np.flatnonzero(dims == d)
            cls_of_dim[d] = len(self.classes)
            self.loc[ids] = np.arange(ids.size)
            self.cls_of_var[ids] = len(self.classes)
            if not ids.size:
                mean = None
            elif isinstance(start, np.ndarray) and start.ndim == 2:  # (V, d) rows
                mean = np.ascontiguousarray(np.take(start, ids, axis=0).T, dtype=float)
            else:
                mean = np.stack([start[i] for i in ids], axis=1)
            V = ids.size
            cl_new = _Class(
                d,
                ids,
                mean,
                np.zeros((d * (d + 1) // 2, V)),
                np.zeros((d, V)),
                None,
                None,
                None,
                None,
                None,
                None,
                np.ones(V, dtype=bool),  # no information yet
            )
            cl_new.iu, cl_new.ju, cl_new.full = tri_index(d)
            cl_new.set_bel(np.zeros((d * (d + 1) // 2 + d, V)))
            cl_new.pending = np.zeros(V, dtype=bool)
            cl_new.resolve = (weakref.ref(self), len(self.classes))
            self.classes.append(cl_new)
        self._cls_of_dim = cls_of_dim
        self.groups: list[_GroupState] = [_GroupState(g, cls_of_dim, []) for g in groups]
        for gs in self.groups:
            gs.damping = self._damping_of(gs.g)
        self._layout()
        self.manifold = np.flatnonzero(~np.asarray(variables.vector, dtype=bool))
        for cl in self.classes:
            cl.man = np.flatnonzero(~np.asarray(variables.vector, dtype=bool)[cl.var])
        # origins of manifold variables: batched arrays per Lie group, per variable its
        # row (``lie_pos``); any other manifold type in a gtsam.Values (``origins``)
        space = np.asarray(variables.space, dtype=object)
        self.space = space
        self.lie: dict[str, list] = {}
        self.lie_pos = np.full(len(dims), -1, dtype=np.int64)
        for name, group in lie.GROUPS.items():
            ids = np.flatnonzero(space == name)
            if ids.size:
                self.lie[name] = [ids, group.read(variables.origins, variables.keys[ids])]
                self.lie_pos[ids] = np.arange(ids.size)
        self.other = np.flatnonzero(space == lie.OTHER)
        self.origins = (
            _subset(variables.origins, [int(variables.keys[i]) for i in self.other])
            if self.other.size
            else gtsam.Values()
        )
        self.iteration = 0
        #: record, per group, which factors had their update in each iteration (after
        #: dropout; a factor that decided to skip still had its update) in ``last_update``
        self.track_updates = False
        self.last_update: dict[int, Array] = {}
        self.lam_change = 0.0
        self._values_cache: gtsam.Values | None = None

    @staticmethod
    def _decays(damping: float) -> int:
        """Updates a silenced factor's damped message decays for before it is dropped.

        With damping α a new message is ``(1 − α)·computed + α·old``, and a factor that
        goes silent (skipped) computes zero: its message decays as ``α^n``. Dropping it at
        once instead (as an undamped update does) makes a factor on its activation
        boundary, e.g. an obstacle hinge, switch fully on and off every update, a limit
        cycle that damping cannot settle. Once ``α^n < 1e-12`` the message is set to zero.
        """
        if damping <= 0.0:
            return 0
        return int(np.ceil(np.log(1e-12) / np.log(damping)))

    def _damping_of(self, group: FactorGroup) -> float:
        """The message damping of ``group``: its own, else the engine's."""
        return float(self.opt.damping if group.damping is None else group.damping)

    def _layout(self) -> None:
        """Place every group's messages in its classes' arrays (offsets, targets, echo
        indices) and allocate the message arrays (zero)."""
        counts = [0] * len(self.classes)
        targets: list[list[Array]] = [[] for _ in self.classes]
        echoes: list[list[Array]] = [[] for _ in self.classes]
        for gs in self.groups:
            g = gs.g
            offs = []
            for d in g.dims:
                c = self._cls_of_dim[d]
                offs.append(counts[c])
                counts[c] += g.size
            gs.off = offs
            if gs.layout is None:  # per slot: local targets, echo slot and row
                a = len(g.dims)
                lay = []
                for s, d in enumerate(g.dims):
                    flat = g.echo[:, s]
                    eslot, erow = flat % a, flat // a
                    if np.any(np.asarray(g.dims)[eslot] != d):
                        raise ValueError(
                            f"group {g.label}: echo points to a slot of another dimension"
                        )
                    own = bool(np.array_equal(eslot, np.full(g.size, s))) and bool(
                        np.array_equal(erow, np.arange(g.size))
                    )
                    lay.append((self.loc[g.var[:, s]], eslot, erow, own))
                gs.layout = lay
                gs.echo_self = [x[3] for x in lay]
                gs.blocks = [
                    _affine_blocks(x[0], self.classes[self._cls_of_dim[d]].var.size)
                    for x, d in zip(lay, g.dims, strict=True)
                ]
            for s, d in enumerate(g.dims):
                c = self._cls_of_dim[d]
                tgt, eslot, erow, own = gs.layout[s]
                targets[c].append(tgt)
                echoes[c].append(erow + offs[s] if own else np.asarray(offs)[eslot] + erow)
        for c, cl in enumerate(self.classes):
            N = counts[c]
            d = cl.d
            cl.part = {gi: None for gi, gs in enumerate(self.groups) if c in gs.cls}
            cl.target = np.concatenate(targets[c]) if targets[c] else np.zeros(0, np.int64)
            cl.echo = np.concatenate(echoes[c]) if echoes[c] else np.zeros(0, np.int64)
            cl.echo_is_self = bool(np.array_equal(cl.echo, np.arange(N)))
            T = d * (d + 1) // 2
            cl.msg, cl.inc = np.zeros((T + d, N)), np.zeros((T + d, N))
            cl.msg_lam, cl.msg_eta = cl.msg[:T], cl.msg[T:]
            cl.inc_lam, cl.inc_eta = cl.inc[:T], cl.inc[T:]

    def set_group_rows(
        self,
        gi: int,
        rows: Array,
        var: Array,
        send: Array,
        echo: Array,
        params: Mapping[str, Array],
    ) -> None:
        """Redefine factors ``rows`` of group ``gi`` in place (e.g. a planner's inter-robot
        copies as pairs of robots come and go): ``var`` ``(n, a)`` variable indices,
        ``send`` ``(n, a)``, ``echo`` ``(n, a)`` group-local flat indices and per-instance
        ``params``. Their messages, incoming messages and state restart from zero, as
        new factors; every other factor keeps its own. Beliefs are stale until
        :meth:`refresh_beliefs`.
        """
        gs = self.groups[gi]
        g = gs.g
        a = len(g.dims)
        rows = np.asarray(rows, dtype=np.int64)
        var = np.asarray(var, dtype=np.int64).reshape(rows.size, a)
        echo = np.asarray(echo, dtype=np.int64).reshape(rows.size, a)
        eslot = echo % a
        if np.any(np.asarray(g.dims)[eslot] != np.asarray(g.dims)[None, :]):
            raise ValueError(f"group {g.label}: echo points to a slot of another dimension")
        g.var[rows] = var
        g.send[rows] = send
        g.echo[rows] = echo
        for k, v in params.items():
            g.params[k][rows] = v
        offs = np.asarray(gs.off)
        own = rows[:, None] * a + np.arange(a)  # each message's own flat index
        for s, c in enumerate(gs.cls):
            cl = self.classes[c]
            idx = gs.off[s] + rows
            cl.target[idx] = self.loc[var[:, s]]
            cl.echo[idx] = offs[eslot[:, s]] + echo[:, s] // a
            cl.msg[:, idx] = 0.0
            cl.inc[:, idx] = 0.0
            # flags stay True only while they hold (False is always safe: the general path)
            if cl.echo_is_self:
                cl.echo_is_self = bool(np.array_equal(cl.echo[idx], idx))
            if gi in cl.part:
                cl.part[gi] = None
        for s in range(a):
            if gs.echo_self[s]:
                gs.echo_self[s] = bool(np.array_equal(echo[:, s], own[:, s]))
            if gs.unique_slot[s]:
                gs.unique_slot[s] = bool(np.bincount(g.var[:, s]).max() <= 1)
            gs.sends[s] = gs.sends[s] or bool(send[:, s].any())  # True is always safe
        gs.needs_inc = [a == 1 or any(gs.sends[:t] + gs.sends[t + 1 :]) for t in range(a)]
        gs.layout = None
        gs.blocks = [None] * a  # (recomputed with the next layout)
        gs.pair_P = None
        gs.sent[rows] = False
        gs.silent[rows] = 0
        gs.active[rows] = False
        gs.linearised[rows] = False
        self._values_cache = None

    def replace_group(self, gi: int, group: FactorGroup) -> tuple[_GroupState, list[tuple]]:
        """Swap group ``gi`` for ``group`` (e.g. a planner's inter-robot factors, which
        change every timestep); every other group keeps its potentials and messages.

        The new group starts unlinearised, with zero messages, as in a new engine
        (``sent`` and ``active`` True until it first updates). Beliefs are stale until
        :meth:`refresh_beliefs`. Returns the old group's state and, per class, its old
        ``(msg, inc)`` arrays, for a caller that carries messages over (the old
        group's slot ``s`` messages are columns ``off[s] : off[s] + size``).
        """
        old_gs = self.groups[gi]
        old = [(cl.msg, cl.inc) for cl in self.classes]
        kept = [(j, gs, list(gs.off)) for j, gs in enumerate(self.groups) if j != gi]
        parts = [dict(cl.part) for cl in self.classes]
        self.groups[gi] = _GroupState(group, self._cls_of_dim, [])
        self.groups[gi].damping = self._damping_of(group)
        self._layout()
        for _j, gs, offs in kept:
            B = gs.g.size
            for s, c in enumerate(gs.cls):
                cl, (msg, inc) = self.classes[c], old[c]
                new = slice(gs.off[s], gs.off[s] + B)
                cl.msg[:, new] = msg[:, offs[s] : offs[s] + B]
                cl.inc[:, new] = inc[:, offs[s] : offs[s] + B]
        for cl, part in zip(self.classes, parts, strict=True):
            for j in cl.part:
                if j != gi:
                    cl.part[j] = part.get(j)
        self._values_cache = None
        return old_gs, old

    # -- state access ------------------------------------------------------------------
    def mean_of(self, i: int) -> Array:
        """Tangent-space mean ``(d,)`` of variable ``i`` (absolute for vectors)."""
        cl = self.classes[self.cls_of_var[i]]
        return cl.mean[:, self.loc[i]].copy()

    def _means_per_slot(self, gs: _GroupState, rows: Array | slice) -> list[Array]:
        """Per slot, the means ``(d_s, b)`` of the variables of ``rows`` of a group."""
        return [
            np.take(self.classes[c].mean, self.loc[gs.g.var[rows, s]], axis=1)
            for s, c in enumerate(gs.cls)
        ]

    def _slot_means(self, gs: _GroupState, rows: Array | slice) -> Array:
        """Stacked means ``(D, b)`` of the variables of ``rows`` of a group."""
        parts = self._means_per_slot(gs, rows)
        return np.concatenate(parts, axis=0) if len(parts) > 1 else parts[0]

    def _lie_values(self, name: str, ids: Array, tangent: Array | None = None) -> Array:
        """Values ``(n, *shape)`` of variables ``ids`` of Lie group ``name``: their origins
        retracted by ``tangent`` ``(n, d)`` (default: their means)."""
        group = lie.GROUPS[name]
        origin = self.lie[name][1][self.lie_pos[ids]]
        if tangent is None and ids.size:  # (a group's variables share one class)
            cl = self.classes[self.cls_of_var[ids[0]]]
            tangent = np.take(cl.mean, self.loc[ids], axis=1).T
        if tangent is None or not np.any(tangent):
            return origin
        return group.retract(origin, tangent)

    def _kind_inputs(self, gs: _GroupState, rows: Array | slice, x: Array) -> list[Array]:
        """A kind group's per-slot inputs for ``rows`` given their stacked means ``x``
        ``(D, b)``: vectors ``(b, d)``, Lie-group values ``(b, *shape)``."""
        g = gs.g
        xs = []
        for s, space in enumerate(g.kind.spaces):
            xm = np.ascontiguousarray(x[gs.slot_idx[s]].T)
            if space == lie.VECTOR:
                xs.append(xm)
            else:
                xs.append(self._lie_values(space, g.var[rows, s], xm))
        return xs

    def values(self) -> gtsam.Values:
        """The current means as ``gtsam.Values``."""
        if self.other.size:
            delta = gtsam.VectorValues()
            for i in self.other:
                delta.insert(int(self.vars.keys[i]), self.mean_of(i))
            out = self.origins.retract(delta)
        else:
            out = gtsam.Values()
        for name, (ids, _) in self.lie.items():
            lie.GROUPS[name].insert(out, self.vars.keys[ids], self._lie_values(name, ids))
        for cl in self.classes:
            for j, v in enumerate(cl.var):
                if self.vars.vector[v]:
                    out.insert(int(self.vars.keys[v]), cl.mean[:, j].copy())
        return out

    # -- manifold re-centring ----------------------------------------------------------
    def recentre(self) -> None:
        """Move manifold origins to the current means and shift every message on them.

        In the old chart a Gaussian ``(η, Λ)`` over ``ξ`` becomes ``(η - Λμ, Λ)`` over
        ``ξ - μ``: messages, incoming messages, beliefs (and their per-group sums), and
        stored potentials that are read again (all but those of nonlinear groups under
        ``"always"``, which relinearise before every use). Means become 0. The work is
        proportional to the variables that moved (a sparse schedule moves few).
        """
        if not self.manifold.size:
            return
        moved_any = np.zeros(len(self.vars.dims), dtype=bool)
        shifts: dict[int, tuple[Array, Array]] = {}  # class -> (moved locals, their means)
        for c, cl in enumerate(self.classes):
            if cl.man is None or cl.man.size == 0:
                continue
            m = np.take(cl.mean, cl.man, axis=1)  # (solves pending means first)
            nz = np.flatnonzero(np.any(m != 0.0, axis=0))
            if not nz.size:
                continue
            shifts[c] = (cl.man[nz], m[:, nz])
            moved_any[cl.var[cl.man[nz]]] = True
        if not shifts:
            return
        for name, entry in self.lie.items():
            ids = entry[0]
            c = int(self.cls_of_var[ids[0]])
            if c not in shifts:
                continue
            loc, m = shifts[c]
            rows = self.lie_pos[self.classes[c].var[loc]]
            mine = rows >= 0  # (a class may hold several groups' variables)
            mine &= self.space[self.classes[c].var[loc]] == name
            if mine.any():
                r = rows[mine]
                entry[1][r] = lie.GROUPS[name].retract(entry[1][r], m[:, mine].T)
        if self.other.size:
            delta = gtsam.VectorValues()
            for i in self.other:
                delta.insert(int(self.vars.keys[i]), self.mean_of(i))
            self.origins = self.origins.retract(delta)
        for c, (loc, m) in shifts.items():
            cl = self.classes[c]
            V = cl.var.size
            if loc.size > V // 4:  # most variables moved: shift every column
                dv = np.zeros((cl.d, V))
                dv[:, loc] = m
                dm = dv[:, cl.target]
                _shift_packed(cl.msg, dm, cl.full)
                _shift_packed(cl.inc, dm, cl.full)
                _shift_packed(cl.bel, dv, cl.full)
                for part in cl.part.values():
                    if part is not None and part.size:
                        _shift_packed(part, dv, cl.full)
            else:  # only the columns of the moved variables and their messages
                where = np.full(V, -1, dtype=np.int64)
                where[loc] = np.arange(loc.size)
                pos = where[cl.target]
                cols = np.flatnonzero(pos >= 0)
                dm = m[:, pos[cols]]
                _shift_columns(cl.msg, cols, dm, cl.full)
                _shift_columns(cl.inc, cols, dm, cl.full)
                _shift_columns(cl.bel, loc, m, cl.full)
                for part in cl.part.values():
                    if part is not None and part.size:
                        _shift_columns(part, loc, m, cl.full)
            cl._mean[:, loc] = 0.0
        fresh = self.opt.relinearize == "always"
        dvs = {}
        for c, (loc, m) in shifts.items():
            dv = np.zeros((self.classes[c].d, self.classes[c].var.size))
            dv[:, loc] = m
            dvs[c] = dv
        for gs in self.groups:
            if gs.g.size == 0 or not any(c in shifts for c in gs.cls):
                continue
            rows = np.flatnonzero(moved_any[gs.g.var].any(axis=1))
            if not rows.size:
                continue
            keep_pot = not (fresh and not gs.g.linear)  # potentials read before relinearising
            if not keep_pot and "lin_mean" not in gs.__dict__:
                continue
            parts = []
            for s, c in enumerate(gs.cls):
                if c in dvs:
                    parts.append(dvs[c][:, self.loc[gs.g.var[rows, s]]])
                else:
                    parts.append(np.zeros((gs.g.dims[s], rows.size)))
            dstack = np.concatenate(parts, axis=0) if len(parts) > 1 else parts[0]
            whole = rows.size == gs.g.size
            sel = slice(None) if whole else rows
            if keep_pot:
                if whole:
                    gs.pot_eta -= matvec(gs.pot_lam, dstack)
                else:
                    gs.pot_eta[:, rows] -= matvec(gs.pot_lam[:, :, rows], dstack)
                gs.pair_P = None
            gs.lin_mean[:, sel] -= dstack
        self._values_cache = None

    # -- linearisation -----------------------------------------------------------------
    def _linearise(self, gs: _GroupState, rows: Array) -> None:
        g = gs.g
        gs.pair_P = None
        x = self._slot_means(gs, rows)  # (D, b)
        if g.kind is not None:
            xs = self._kind_inputs(gs, rows, x)
            params = {k: v[rows] for k, v in g.params.items()}
            new = g.kind.advance(xs, params)
            if new:
                for k, v in new.items():
                    g.params[k][rows] = v
                params = {k: v[rows] for k, v in g.params.items()}
            fused = getattr(g.kind, "rank1_potentials", None) if gs.rank1 else None
            if fused is not None:
                # the skip test and the rank-1 potentials from one pass, batch last
                skip, eta, vec = fused(xs, params)
                act = ~np.asarray(skip, dtype=bool).reshape(rows.size)
                gs.active[rows] = act
                if not act.all():  # as below: only the factors that send a message
                    rows, x = rows[act], x[:, act]
                    eta, vec = eta[:, act], vec[:, act]
                    if rows.size == 0:
                        return
                gs.pot_eta[:, rows] = eta
                gs.vec[:, rows] = vec
            else:
                skip = g.kind.skip(xs, params)
                if skip is not None:
                    act = ~np.asarray(skip, dtype=bool).reshape(rows.size)
                    gs.active[rows] = act
                    if not act.all():  # linearise only the factors that send a message
                        # (a skipped factor's stored potential goes stale unused: its
                        # message is zero)
                        rows, x = rows[act], x[:, act]
                        xs = [xi[act] for xi in xs]
                        params = {k: v[act] for k, v in params.items()}
                        if rows.size == 0:
                            gs.linearised[rows] = True
                            return
                else:
                    gs.active[rows] = True
                fast = None if gs.rank1 else getattr(g.kind, "linearize_batch_last", None)
                if fast is not None:  # batch-last potentials, nothing to transpose
                    eta, lam = self._fast_potentials(fast, xs, params, x)
                    if rows.size == g.size and gs._lam is not None:
                        gs._lam, gs.pot_eta = lam, eta  # (rows are all rows, in order)
                    else:
                        gs.full_potentials()[:, :, rows] = lam
                        gs.pot_eta[:, rows] = eta
                else:
                    if all(sp == lie.VECTOR for sp in g.kind.spaces):
                        lin = g.kind.linearize(xs, params)
                    else:  # potentials in the chart at the origins: x0 = tangent means
                        lin = g.kind.linearize(xs, params, x0=x.T)
                    gs.pot_eta[:, rows] = lin.eta.T
                    if gs.rank1 and lin.row is not None:
                        # scalar residual: the potential is v vᵀ, v the whitened Jacobian row
                        gs.vec[:, rows] = np.ascontiguousarray(lin.row.T)  # (D, b)
                    else:
                        gs.full_potentials()[:, :, rows] = np.moveaxis(lin.lam, 0, -1)
        else:
            vals = self._gtsam_values()
            for j, r in enumerate(rows):
                f = g.factors[r]
                jf = f.linearize(vals)
                A, b = jf.jacobian()
                if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
                    names = ", ".join(key_name(self.vars.keys[v]) for v in g.var[r])
                    raise ValueError(
                        f"factor {g.source[r]} ({g.label} on {names}) linearised to a "
                        "non-finite Jacobian or error"
                    )
                lam = A.T @ A
                gs.full_potentials()[:, :, r] = lam
                gs.pot_eta[:, r] = A.T @ b + lam @ x[:, j]
                gs.active[r] = True
        if gs.rank1:
            v = gs.vec[:, rows]
            finite = np.isfinite(v).all(axis=0)
        # (rows come sorted from flatnonzero: all of them are a slice, no gather)
        sel = slice(None) if rows.size == g.size else rows
        if not gs.rank1:
            finite = np.isfinite(gs.pot_lam[:, :, sel]).all(axis=(0, 1))
        finite &= np.isfinite(gs.pot_eta[:, sel]).all(axis=0)
        if not finite.all():
            raise self._nonfinite_potential(g, rows[np.flatnonzero(~finite)[0]])
        for s, ix in enumerate(gs.slot_idx):
            sl = slice(int(ix[0]), int(ix[-1]) + 1)
            if gs.rank1:  # max |v_i v_j| over the slot's block is its largest v_i²
                vs = np.abs(v[sl]).max(axis=0)
                gs.noise[s][rows] = _NOISE * (vs * vs)
            else:
                gs.noise[s][rows] = _NOISE * np.abs(gs._lam[sl, sl][:, :, sel]).max(axis=(0, 1))
        gs.linearised[rows] = True
        gs.lin_mean[:, rows] = x

    @staticmethod
    def _fast_potentials(fast, xs: list[Array], params: dict, x: Array) -> tuple[Array, Array]:
        """A kind's ``linearize_batch_last`` over blocks of at most ``_BLOCK`` rows (its
        temporaries then stay in cache: ~2x faster than one call on 64k rows)."""
        n = x.shape[1]
        if n <= _BLOCK:
            eta, lam, _ = fast(xs, params, x)
            return eta, lam
        D = x.shape[0]
        size = -(-n // -(-n // _BLOCK))
        eta, lam = np.empty((D, n)), np.empty((D, D, n))
        for start in range(0, n, size):
            sl = slice(start, min(n, start + size))
            block = {k: v[sl] for k, v in params.items()}
            e_b, l_b, _ = fast([xi[sl] for xi in xs], block, x[:, sl])
            eta[:, sl], lam[:, :, sl] = e_b, l_b
        return eta, lam

    def _nonfinite_potential(self, g: FactorGroup, r: int) -> GBPDivergenceError:
        """The error for factor ``r`` of ``g`` whose potential came out non-finite."""
        keys = tuple(int(self.vars.keys[v]) for v in g.var[r])
        names = ", ".join(key_name(k) for k in keys)
        return GBPDivergenceError(
            f"{g.label} factor on {names} linearised to a non-finite potential at "
            f"iteration {self.iteration} (the estimate of {names} diverged)",
            keys=keys,
        )

    def load_potentials(
        self, gi: int, lam: Array, eta: Array, noise: list[Array] | None = None
    ) -> None:
        """Set the potentials of linear group ``gi`` as if it had been linearised.

        For callers that already know them (e.g. a planner rebuilding an engine whose
        linear factors are the same every timestep). ``lam`` ``(D, D, B)``, ``eta``
        ``(D, B)``; ``noise``: per slot the ``(B,)`` cancellation-noise levels
        (default: computed from ``lam`` as linearisation does). The group must be
        linear (its potential does not depend on the means).
        """
        gs = self.groups[gi]
        if not gs.g.linear:
            raise ValueError(f"group {gs.g.label} is not linear: its potentials are not fixed")
        B = gs.g.size
        if lam.shape != (gs.D, gs.D, B) or eta.shape != (gs.D, B):
            raise ValueError(f"group {gs.g.label}: potentials of the wrong shape")
        if not (np.isfinite(lam).all() and np.isfinite(eta).all()):
            raise ValueError(f"group {gs.g.label}: non-finite potentials")
        gs._lam = lam
        gs.rank1 = False
        gs.pair_P = None
        gs.pot_eta = eta
        for s, ix in enumerate(gs.slot_idx):
            if noise is not None:
                gs.noise[s] = noise[s]
            else:
                sl = slice(int(ix[0]), int(ix[-1]) + 1)
                gs.noise[s] = _NOISE * np.abs(lam[sl, sl]).max(axis=(0, 1))
        gs.active[:] = True
        gs.linearised[:] = True
        gs.lin_mean = self._slot_means(gs, slice(None))

    def _gtsam_values(self) -> gtsam.Values:
        if self._values_cache is None:
            self._values_cache = self.values()
        return self._values_cache

    # -- one iteration -----------------------------------------------------------------
    def iterate(
        self,
        update: Mapping[int, Array] | None = None,
        refresh: Mapping[int, Array] | None = None,
        relinearise_all: bool = False,
        receive_all: bool = True,
        means: bool = True,
        keep_incoming: bool = True,
    ) -> float | None:
        """Run one GBP iteration; returns the largest change of any mean.

        Args:
            update: per group index, a ``(B,)`` bool mask of the factors that
                update their outgoing messages (default: all).
            refresh: per class index, an ``(N_c,)`` bool mask of the variable →
                factor messages that are refreshed (default: all; False keeps
                the stale message, e.g. across a failed radio link).
            relinearise_all: relinearise every updated nonlinear factor this
                iteration, whatever the policy.
            receive_all: refresh the variable → factor messages of every updating
                factor, skipped or not (default). False refreshes only those of
                factors that compute a message (active, or with a non-zero message
                to clear): a caller that refreshes everything at the end of a round
                (e.g. the last external iteration of a planner timestep) gets the
                same result for much less work when most factors are skipped.
            means: solve the means now (default). False leaves them to be solved when
                next read (the same numbers, to rounding), and returns None: for a
                caller whose next iteration needs no means (e.g. only linear factors
                update), which saves a solve per variable.
            keep_incoming: store the variable → factor messages received (default).
                False lets a fused rank-1 group (see :meth:`_fused_rank1`) skip the
                stores: for a caller that never reads a received message in a later
                iteration (every update receives first, and its last iteration keeps
                them), e.g. a planner's inter-robot copies within a timestep.
        """
        self.iteration += 1
        self.recentre()
        self.last_update = {}
        # 2. factor -> variable messages
        for gi, gs in enumerate(self.groups):
            B = gs.g.size
            if B == 0:
                continue
            mask = None if update is None else update.get(gi)
            if mask is None:
                upd = np.ones(B, dtype=bool)
            else:
                upd = np.asarray(mask, dtype=bool).copy()
            if self.opt.dropout > 0.0:
                upd &= self.rng.random(B) >= self.opt.dropout
            if self.track_updates:
                self.last_update[gi] = upd.copy()
            if not upd.any():
                continue
            if self._fused_rank1(gs, relinearise_all):
                changed, parts = self._rank1_step(gs, upd, refresh, receive_all, keep_incoming)
                if changed:
                    for c in set(gs.cls):
                        self.classes[c].part[gi] = None if parts is None else parts.get(c)
                        self.classes[c].dirty = True
                continue
            if self._linear_pair(gs, upd, refresh):
                self._linear_pair_step(gs)
                self.classes[gs.cls[0]].part[gi] = None
                continue
            need = upd & ~gs.linearised
            if not gs.g.linear and self.opt.relinearize != "never":
                if self.opt.relinearize == "always" or relinearise_all:
                    need |= upd
                else:
                    moved = np.abs(self._slot_means(gs, slice(None)) - gs.lin_mean).max(0)
                    need |= upd & (moved > self.opt.relinearize_threshold)
            if need.any():
                self._linearise(gs, np.flatnonzero(need))
            # every updating factor receives (a robot hears its neighbours even while
            # their factor is skipped), but a skipped factor whose message is already
            # zero has nothing to send
            if receive_all:
                self._refresh_incoming(gs, None if upd.all() else np.flatnonzero(upd), refresh)
            upd &= gs.active | gs.sent
            if not upd.any():
                continue
            if not receive_all:
                self._refresh_incoming(gs, None if upd.all() else np.flatnonzero(upd), refresh)
            rows = None if upd.all() else np.flatnonzero(upd)
            # few rows update (a sparse schedule): their message changes are added to the
            # group's per-variable sums instead of re-summing the whole group
            old = self._old_messages(gi, rows)
            self._update_messages(gs, rows)
            self._mark_sent(gs, np.flatnonzero(upd), gs.active[upd])
            if old is None:
                for c in set(gs.cls):
                    self.classes[c].part[gi] = None
            else:
                self._add_message_changes(gi, rows, old)
        # 3. beliefs and means
        change = 0.0
        self.lam_change = 0.0
        for c in range(len(self.classes)):
            change = max(change, self._update_beliefs(c, means))
        self._values_cache = None
        return change if means else None

    def _mark_sent(self, gs: _GroupState, rows: Array, active: Array) -> None:
        """After ``rows`` updated: which still hold a message (active ones, and silenced
        ones whose damped message is still decaying), and their silence counters."""
        gs.silent[rows] = np.where(active, 0, gs.silent[rows] + 1)
        if gs.damping > 0.0:
            decaying = gs.sent[rows] & (gs.silent[rows] < self._decays(gs.damping))
            gs.sent[rows] = active | decaying
        else:
            gs.sent[rows] = active

    def _old_messages(self, gi: int, rows: Array | None) -> list | None:
        """The messages of ``rows`` of group ``gi`` before an update, when few rows update
        and the group's sums exist (see :meth:`_add_message_changes`); else None."""
        gs = self.groups[gi]
        if rows is None or rows.size * 8 > gs.g.size:
            return None
        if any(self.classes[c].part.get(gi) is None for c in gs.cls):
            return None
        if any(self.classes[c].part[gi].size == 0 for c in gs.cls):
            return None
        return [
            np.take(self.classes[c].msg, gs.off[s] + rows, axis=1) for s, c in enumerate(gs.cls)
        ]

    def _add_message_changes(self, gi: int, rows: Array, old: list) -> None:
        """Add the change of the messages of ``rows`` to group ``gi``'s per-variable sums
        (``cl.part``) in place; the class's beliefs are then re-summed from the parts."""
        gs = self.groups[gi]
        for s, c in enumerate(gs.cls):
            cl = self.classes[c]
            m = gs.off[s] + rows
            delta = np.take(cl.msg, m, axis=1) - old[s]
            part = cl.part[gi]
            R = part.shape[0]
            np.add.at(part, (np.arange(R)[:, None], cl.target[m][None, :]), delta)
            cl.dirty = True

    def _linear_pair(
        self, gs: _GroupState, upd: Array, refresh: Mapping[int, Array] | None
    ) -> bool:
        """Whether a group updates by :meth:`_linear_pair_step`: a linearised linear
        binary group (slots of one class, laid out side by side) updating as a whole,
        every factor sending both ways, nothing held stale, undamped."""
        g = gs.g
        return (
            len(g.dims) == 2
            and g.linear
            and gs.cls[0] == gs.cls[1]
            and gs.off[1] == gs.off[0] + g.size
            and all(gs.echo_self)
            and gs.damping == 0.0
            and (refresh is None or gs.cls[0] not in refresh)
            and bool(upd.all())
            and bool(gs.linearised.all())
            and bool(gs.active.all())
            and bool(g.send.all())
        )

    def _linear_pair_step(self, gs: _GroupState) -> None:
        """The update of a :meth:`_linear_pair` group (e.g. a planner's dynamics chain):
        both slots receive in one gather (their messages are adjacent), both send in one
        :meth:`_pair_messages` call, the numbers of the generic update."""
        cl = self.classes[gs.cls[0]]
        B = gs.g.size
        both = slice(gs.off[0], gs.off[0] + 2 * B)  # slot 0's messages, then slot 1's
        if gs.blocks[0] is not None and gs.blocks[1] is not None:
            R = cl.bel.shape[0]
            x = np.empty((R, 2 * B))
            for s in (0, 1):  # regular blocks of variables (chains): strided copies
                n1, n2 = gs.blocks[s][1:3]
                x[:, s * B : (s + 1) * B].reshape(R, n1, n2)[...] = _block_view(
                    cl.bel, gs.blocks[s]
                )
        else:
            x = np.take(cl.bel, cl.target[both], axis=1)
        x -= cl.msg[:, both]
        cl.inc[:, both] = x
        T = cl.iu.size
        inc = [(x[:T, :B], x[T:, :B]), (x[:T, B:], x[T:, B:])]
        (l0, e0), (l1, e1) = self._pair_messages(
            gs, slice(0, B), gs._lam, gs.pot_eta, inc
        )
        cl.msg_lam[:, both.start : both.start + B] = l0
        cl.msg_eta[:, both.start : both.start + B] = e0
        cl.msg_lam[:, both.start + B : both.stop] = l1
        cl.msg_eta[:, both.start + B : both.stop] = e1
        gs.sent[:] = True

    def _fused_rank1(self, gs: _GroupState, relinearise_all: bool) -> bool:
        """Whether a group updates by :meth:`_rank1_step`: a binary kind with a scalar
        residual and a fused ``rank1_potentials``, relinearised at every update."""
        return (
            gs.rank1
            and getattr(gs.g.kind, "rank1_potentials", None) is not None
            and all(sp == lie.VECTOR for sp in gs.g.kind.spaces)
            and not gs.g.linear
            and (self.opt.relinearize == "always" or relinearise_all)
        )

    def _rank1_step(
        self,
        gs: _GroupState,
        upd: Array,
        refresh: Mapping[int, Array] | None,
        receive_all: bool,
        keep_incoming: bool = True,
    ) -> tuple[bool, dict | None]:
        """The update of a :meth:`_fused_rank1` group in one pass, the numbers of the
        generic one (relinearise, receive, send by Sherman–Morrison, skipped factors
        send zero): the potentials feed the messages directly. Returns whether any
        message changed and, when every factor holding a message updated, the group's
        messages summed per variable per class (else None: summed when needed)."""
        g = gs.g
        # every factor that holds a message updates: the group's sums are those of the
        # new messages alone
        covers = not np.any(gs.sent > upd)  # (sent and not updating)
        fresh: dict | None = {} if covers else None
        rows = np.flatnonzero(upd)
        xs = [x.T for x in self._means_per_slot(gs, rows)]  # per slot (b, d_s)
        params = {k: np.take(v, rows, axis=0) for k, v in g.params.items()}
        new = g.kind.advance(xs, params)
        if new:
            for k, v in new.items():
                g.params[k][rows] = v
            params = {k: np.take(v, rows, axis=0) for k, v in g.params.items()}
        skip, eta, vec = g.kind.rank1_potentials(xs, params)
        act = ~np.asarray(skip, dtype=bool).reshape(rows.size)
        gs.active[rows] = act
        if receive_all:
            inc = self._refresh_incoming(gs, rows, refresh, keep_incoming)
        every = bool(act.all())
        work = act if every else act | gs.sent[rows]  # rows that compute (or clear)
        all_work = every or bool(work.all())
        if not (all_work or work.any()):
            return False, None
        pos = None  # position of each row in the refreshed rows (None: the same)
        if not receive_all:
            if all_work:
                inc = self._refresh_incoming(gs, rows, refresh, keep_incoming)
            else:
                sub = np.flatnonzero(work)
                inc = self._refresh_incoming(gs, rows[sub], refresh, keep_incoming)
                pos = np.cumsum(work) - 1
        if every:
            a_loc, a_rows = None, rows
            clear = rows[:0]
        else:
            a_loc = np.flatnonzero(act)
            a_rows = rows[a_loc]
            clear = rows[work & ~act]  # skipped factors that still hold a message
            eta, vec = eta[:, a_loc], vec[:, a_loc]
        if a_rows.size:
            if not (np.isfinite(vec).all() and np.isfinite(eta).all()):
                bad = np.flatnonzero(~(np.isfinite(vec).all(0) & np.isfinite(eta).all(0)))
                raise self._nonfinite_potential(g, a_rows[bad[0]])
            gs.linearised[a_rows] = True
            # under "always" the stored potentials and linearisation points are never
            # read again (every update relinearises): only a threshold policy's later
            # generic updates and its staleness test need them
            store = self.opt.relinearize != "always"
            if store:
                x = np.concatenate([xi.T for xi in xs], axis=0)  # (D, b)
                gs.lin_mean[:, a_rows] = x if a_loc is None else x[:, a_loc]
                gs.pot_eta[:, a_rows] = eta
                gs.vec[:, a_rows] = vec
            # coordinates the potentials touch (an inter-robot factor: positions only)
            touched = (vec != 0.0).any(axis=1)
            support = [np.flatnonzero(touched[ix[0] : ix[-1] + 1]) for ix in gs.slot_idx]
            starts = [int(ix[0]) for ix in gs.slot_idx]
            if a_loc is None:
                p_loc = pos
            else:
                p_loc = a_loc if pos is None else pos[a_loc]
            tol = self.opt.pivot_tolerance
            for s, c in enumerate(gs.cls):
                if not (store or gs.sends[s]):
                    continue
                send_s = g.send[a_rows, s]
                # the slot's largest |v_i v_j| is its largest v_i² (over its support)
                rows_s = int(gs.slot_idx[s][0]) + support[s]
                vs = np.abs(vec[rows_s[0]]) if rows_s.size else np.zeros(vec.shape[1])
                for i in rows_s[1:]:
                    vs = np.maximum(vs, np.abs(vec[i]))
                noise = _NOISE * (vs * vs)
                if store:
                    gs.noise[s][a_rows] = noise
                if not send_s.any():
                    continue
                r = 1 - s
                cl = self.classes[c]
                C, cv = inc[r]
                if p_loc is not None:
                    C, cv = np.take(C, p_loc, axis=1), np.take(cv, p_loc, axis=1)
                geom = (starts[s], g.dims[s], starts[r], g.dims[r], C, cv)
                if support[r].size < g.dims[r]:
                    lam, eta_s = schur_rows_rank1_support(
                        eta, vec, *geom, support[s], support[r], tol
                    )
                else:
                    lam, eta_s = schur_rows_rank1(None, eta, vec, *geom, tol)
                if support[s].size < g.dims[s]:
                    eta_s = _clean_support(lam, eta_s, noise, cl.full, support[s])
                else:
                    eta_s = _clean(lam, eta_s, noise, cl.full)
                if not send_s.all():
                    lam = np.where(send_s, lam, 0.0)
                    eta_s = np.where(send_s, eta_s, 0.0)
                m = gs.off[s] + a_rows
                if gs.damping > 0.0:  # (1 - α)·new + α·old, as the generic update
                    alpha = gs.damping
                    lam = (1.0 - alpha) * lam + alpha * cl.msg_lam[:, m]
                    eta_s = (1.0 - alpha) * eta_s + alpha * cl.msg_eta[:, m]
                cl.msg_lam[:, m] = lam
                cl.msg_eta[:, m] = eta_s
                if fresh is not None:
                    part = _scatter_sum(np.concatenate([lam, eta_s]), cl.target[m], cl.var.size)
                    fresh[c] = part if c not in fresh else fresh[c] + part
        if clear.size:
            decay = gs.damping > 0.0
            if decay:  # a silenced factor's damped message decays (see _decays)
                keep = gs.silent[clear] + 1 < self._decays(gs.damping)
                if keep.any():
                    fresh = None  # the decaying messages are not in the fresh sums
            for s, c in enumerate(gs.cls):
                if not gs.sends[s]:
                    continue  # this slot never holds a message
                cl = self.classes[c]
                idx = gs.off[s] + clear
                if decay:
                    cl.msg_lam[:, idx] = np.where(keep, gs.damping * cl.msg_lam[:, idx], 0.0)
                    cl.msg_eta[:, idx] = np.where(keep, gs.damping * cl.msg_eta[:, idx], 0.0)
                else:
                    cl.msg_lam[:, idx] = 0.0
                    cl.msg_eta[:, idx] = 0.0
        if all_work:
            self._mark_sent(gs, rows, act)
        else:
            self._mark_sent(gs, rows[work], act[work])
        if fresh is not None:
            V = {c: self.classes[c].var.size for c in gs.cls}
            fresh = {c: fresh.get(c, np.zeros((0, V[c]))) for c in gs.cls}
        return True, fresh

    def _refresh_incoming(
        self,
        gs: _GroupState,
        rows: Array | None,
        refresh: Mapping[int, Array] | None,
        store: bool = True,
    ) -> dict[int, tuple[Array, Array]]:
        """Variable → factor messages of the ``rows`` about to update (None: all).

        Belief minus the echo message (by default the factor's own message to that
        variable), from the beliefs of the previous iteration; a message whose
        ``refresh`` entry is False keeps its stale value. Returns, per slot whose
        incoming messages are used, the messages of ``rows`` (packed ``Λ``, ``η``).
        """
        out = {}
        a = len(gs.cls)
        for s, c in enumerate(gs.cls):
            if a > 1 and not gs.needs_inc[s]:
                continue  # no other slot ever sends: this incoming message is never used
            cl = self.classes[c]
            mask = None if refresh is None else refresh.get(c)
            if rows is None:
                m = slice(gs.off[s], gs.off[s] + gs.g.size)
                tgt, echo = cl.target[m], cl.echo[m]
            else:
                m = gs.off[s] + rows
                tgt, echo = cl.target[m], cl.echo[m]
            # (np.take: a gather along the batch axis ~2x faster than fancy indexing)
            src = m if cl.echo_is_self or gs.echo_self[s] else echo
            x = np.take(cl.bel, tgt, axis=1)
            if isinstance(src, slice):
                x -= cl.msg[:, src]
            else:
                x -= np.take(cl.msg, src, axis=1)
            if mask is not None:
                keep = np.flatnonzero(~np.asarray(mask[m], dtype=bool))
                if keep.size:
                    mk = keep + m.start if isinstance(m, slice) else m[keep]
                    x[:, keep] = np.take(cl.inc, mk, axis=1)
            if store:
                cl.inc[:, m] = x
            T = cl.iu.size
            out[s] = (x[:T], x[T:])
        return out

    def _update_messages(self, gs: _GroupState, rows: Array | None) -> None:
        """Recompute the outgoing messages of ``rows`` (None: all), in cache-sized blocks."""
        n = gs.g.size if rows is None else rows.size
        size = -(-n // -(-n // _BLOCK))  # equal blocks of at most _BLOCK
        for start in range(0, n, size):
            stop = min(n, start + size)
            self._messages_block(gs, slice(start, stop) if rows is None else rows[start:stop])

    def _messages_block(self, gs: _GroupState, sel: slice | Array) -> None:
        g = gs.g
        a = len(g.dims)
        tol = self.opt.pivot_tolerance
        P = None if gs.rank1 else gs._lam[:, :, sel]
        q = gs.pot_eta[:, sel]
        if isinstance(sel, slice):
            msel = [slice(off + sel.start, off + sel.stop) for off in gs.off]
        else:
            msel = [off + sel for off in gs.off]
        cls = [self.classes[c] for c in gs.cls]
        inc = []
        for cl, m in zip(cls, msel, strict=True):
            x = cl.inc[:, m] if isinstance(m, slice) else np.take(cl.inc, m, axis=1)
            inc.append((x[: cl.iu.size], x[cl.iu.size :]))
        active = gs.active[sel]
        send = g.send[sel]
        starts = [int(ix[0]) for ix in gs.slot_idx]
        slots = [slice(int(ix[0]), int(ix[-1]) + 1) for ix in gs.slot_idx]
        full = None
        pre = None
        if (
            a == 2
            and P is not None
            and gs.cls[0] == gs.cls[1]
            and g.dims[0] == g.dims[1]
            and send.any(axis=0).all()
        ):
            pre = self._pair_messages(gs, sel, P, q, inc)
        for s in range(a):
            send_s = send[:, s]
            if not send_s.any():
                continue
            cl, m = cls[s], msel[s]
            Ls = slots[s]
            if pre is not None:
                new_lam, new_eta = pre[s]
            elif a == 1:
                new_lam, new_eta = P[cl.iu, cl.ju], q
            elif a == 2:
                r = 1 - s
                geom = (starts[s], g.dims[s], starts[r], g.dims[r], inc[r][0], inc[r][1], tol)
                if gs.rank1:
                    new_lam, new_eta = schur_rows_rank1(P, q, gs.vec[:, sel], *geom)
                else:
                    new_lam, new_eta = schur_rows(P, q, *geom)
                new_eta = _clean(new_lam, new_eta, gs.noise[s][sel], cl.full)
            else:
                if full is None:
                    full_lam, full_eta = P.copy(), q.copy()
                    for t in range(a):
                        full_lam[slots[t], slots[t]] += cls[t].unpack(inc[t][0])
                        full_eta[slots[t]] += inc[t][1]
                    full = True
                # the slot's own incoming message is excluded from its outgoing one
                own = cl.unpack(inc[s][0])
                full_lam[Ls, Ls] -= own
                full_eta[Ls] -= inc[s][1]
                new_lam, new_eta = schur_message(full_lam, full_eta, gs.slot_idx[s], tol)
                new_lam = new_lam[cl.iu, cl.ju]
                new_eta = _clean(new_lam, new_eta, gs.noise[s][sel], cl.full)
                full_lam[Ls, Ls] += own
                full_eta[Ls] += inc[s][1]
            ok = active & send_s
            if gs.damping > 0.0:
                damp = gs.damping
                old_lam, old_eta = cl.msg_lam[:, m], cl.msg_eta[:, m]
                new_lam = (1.0 - damp) * new_lam + damp * old_lam
                new_eta = (1.0 - damp) * new_eta + damp * old_eta
                if not ok.all():  # a silenced factor's message decays (see _decays)
                    dec = ~active & send_s & (gs.silent[sel] + 1 < self._decays(damp))
                    new_lam = np.where(ok, new_lam, np.where(dec, damp * old_lam, 0.0))
                    new_eta = np.where(ok, new_eta, np.where(dec, damp * old_eta, 0.0))
            elif not ok.all():  # undamped, a skipped factor sends nothing at once
                new_lam = np.where(ok, new_lam, 0.0)
                new_eta = np.where(ok, new_eta, 0.0)
            cl.msg_lam[:, m] = new_lam
            cl.msg_eta[:, m] = new_eta

    def _pair_messages(
        self, gs: _GroupState, sel: slice | Array, P: Array, q: Array, inc: list
    ) -> list[tuple[Array, Array]]:
        """Both slots' messages of a binary group (slots of one class) in one kernel call.

        The first slot's problem is the second's with the slots swapped, so the two are
        stacked along the batch axis (``2b`` columns: slot 1's messages, then slot 0's)
        and :func:`schur_rows` runs once (the same arithmetic per column: the messages
        are those of two calls). The incoming messages are then slot 0's, then slot 1's:
        for the whole group that is one slice of the class array. For a linear group the
        swapped-and-stacked potentials and noise levels are kept.
        """
        d = gs.g.dims[0]
        n = q.shape[1]
        cl = self.classes[gs.cls[0]]
        whole = isinstance(sel, slice) and sel.start == 0 and sel.stop == gs.g.size
        cached = gs.pair_P if whole else None
        if cached is None:
            perm = np.r_[d : 2 * d, 0:d]
            P2 = np.concatenate([P[perm][:, perm], P], axis=2)
            q2 = np.concatenate([q[perm], q], axis=1)
            noise2 = np.concatenate([gs.noise[1][sel], gs.noise[0][sel]])
            if whole and gs.g.linear:
                gs.pair_P = (P2, q2, noise2)
        else:
            P2, q2, noise2 = cached
        B = gs.g.size
        if whole and gs.off[1] == gs.off[0] + B:
            both = cl.inc[:, gs.off[0] : gs.off[0] + 2 * B]  # slot 0's, then slot 1's
            T = cl.iu.size
            C2, c2 = both[:T], both[T:]
        else:
            C2 = np.concatenate([inc[0][0], inc[1][0]], axis=1)
            c2 = np.concatenate([inc[0][1], inc[1][1]], axis=1)
        lam2, eta2 = schur_rows(P2, q2, 0, d, d, d, C2, c2, self.opt.pivot_tolerance)
        eta2 = _clean(lam2, eta2, noise2, cl.full)
        return [(lam2[:, n:], eta2[:, n:]), (lam2[:, :n], eta2[:, :n])]

    def _update_beliefs(self, c: int, means: bool = True) -> float:
        """Beliefs of a class from its messages, then (``means``) a Newton step of the means.

        Each group's messages are summed per variable once (``cl.part``) and kept
        until the group updates again, so an iteration in which only some groups
        update re-sums only theirs; a group's rows that sent nothing (skipped
        factors, whose messages are zero) are left out of its sum.
        """
        cl = self.classes[c]
        d, V = cl.d, cl.var.size
        if V == 0:
            return 0.0
        stale = [gi for gi, p in cl.part.items() if p is None]
        if not stale and not cl.dirty and cl.part:
            # no message changed: beliefs are where they were (means may be pending)
            return self._solve_means(c) if means else 0.0
        for gi in stale:
            cl.part[gi] = self._group_sum(c, gi)
        parts = [p for p in cl.part.values() if p is not None and p.size]
        if parts:
            bel = parts[0].copy()  # (T + d, V): packed precisions over information
            for p in parts[1:]:
                bel += p
        else:
            bel = np.zeros((cl.iu.size + d, V))
        if means:  # the convergence measure of a caller that watches the iterations
            lam = bel[: cl.iu.size]
            scale = np.abs(lam).max(axis=0)
            rel = np.abs(lam - cl.bel_lam).max(axis=0) / np.where(scale > 0, scale, 1.0)
            self.lam_change = max(self.lam_change, float(rel.max()))
        # a mean moves only where its belief did (the Newton step of an unchanged
        # belief is rounding): the step is solved for those variables only
        cl.pending |= (bel != cl.bel).any(axis=0)
        cl.set_bel(bel)
        cl.dirty = False
        return self._solve_means(c) if means else 0.0

    def _solve_means(self, c: int) -> float:
        """Newton step of the means of class ``c`` whose beliefs changed since the last
        solve (the step of an unchanged belief is rounding); returns the largest step."""
        cl = self.classes[c]
        V = cl.var.size
        moved = np.flatnonzero(cl.pending)
        if moved.size == 0:
            return 0.0
        lam, eta = cl.bel_lam, cl.bel_eta
        every = moved.size == V
        if not every:
            lam = np.take(lam, moved, axis=1)
            eta = np.take(eta, moved, axis=1)
        mean = cl._mean if every else np.take(cl._mean, moved, axis=1)
        step, deficient = newton_step_packed(
            lam, eta, mean, self.opt.pivot_tolerance, self.opt.rank_tolerance
        )
        if deficient.any():  # a belief without full rank keeps its whole previous mean
            step[:, deficient] = 0.0
        new = mean + step
        if not np.all(np.isfinite(new)):
            bad = np.flatnonzero(~np.all(np.isfinite(new), axis=0))
            bad = bad if every else moved[bad]
            keys = tuple(int(self.vars.keys[cl.var[b]]) for b in bad)
            raise GBPDivergenceError(
                f"GBP mean of {key_name(keys[0])} became non-finite at iteration "
                f"{self.iteration}",
                keys=keys,
            )
        change = float(np.abs(step).max()) if step.size else 0.0
        if every:
            cl.deficient = deficient
            cl.mean = new
        else:
            cl.deficient = cl.deficient.copy()
            cl.deficient[moved] = deficient
            cl.mean = cl._mean.copy()
            cl._mean[:, moved] = new
        cl.pending = np.zeros(V, dtype=bool)
        return change

    def _group_sum(self, c: int, gi: int) -> Array:
        """The messages of group ``gi`` into class ``c`` summed per variable, ``(T + d, V_c)``
        (``(0, V_c)``: all zero)."""
        gs, cl = self.groups[gi], self.classes[c]
        V, B = cl.var.size, gs.g.size
        out = None
        for s, cs in enumerate(gs.cls):
            if cs != c:
                continue
            send = gs.g.send[:, s]
            if gs.sent.all() and send.all():
                if B == cl.target.size:  # the whole class: no gather
                    idx, msg = slice(None), cl.msg
                else:
                    idx = slice(gs.off[s], gs.off[s] + B)
                    msg = cl.msg[:, idx]
            else:
                idx = gs.off[s] + np.flatnonzero(gs.sent & send)
                if idx.size == 0:
                    continue
                msg = np.take(cl.msg, idx, axis=1)
            R = msg.shape[0]
            blocks = gs.blocks[s] if isinstance(idx, slice) and gs.unique_slot[s] else None
            if blocks is not None:  # regular blocks of variables: strided views, no gather
                src = msg.reshape(R, blocks[1], blocks[2])
                if out is None:
                    out = np.zeros((R, V))
                    _block_view(out, blocks)[...] = src
                else:
                    dst = _block_view(out, blocks)
                    dst += src
                continue
            tgt = cl.target[idx]
            if gs.unique_slot[s]:  # each variable receives at most one of the slot's messages
                if out is None:
                    out = np.zeros((R, V))
                    out[:, tgt] = msg
                else:
                    out[:, tgt] += msg
                continue
            summed = _scatter_sum(msg, tgt, V)
            if out is None:
                out = summed
            else:
                out += summed
        return np.zeros((0, V)) if out is None else out

    def refresh_beliefs(
        self, means: bool = True, groups: list[int] | None = None
    ) -> float | None:
        """Recompute the beliefs from the stored messages and update the means.

        For callers that edit messages directly (e.g. carrying messages over to a
        rebuilt engine): ``groups`` names the groups whose messages were edited
        (default: all). Returns the largest change of any mean (``means=False``:
        None, the means are solved when next read, as :meth:`iterate`).
        """
        self.lam_change = 0.0
        for cl in self.classes:
            for gi in cl.part if groups is None else groups:
                if gi in cl.part:
                    cl.part[gi] = None
        change = max(
            (self._update_beliefs(c, means) for c in range(len(self.classes))), default=0.0
        )
        return change if means else None

    # -- results -----------------------------------------------------------------------
    def covariances(self) -> dict[int, Array]:
        """Marginal covariance ``(d, d)`` per key, from the current beliefs."""
        out: dict[int, Array] = {}
        for cl in self.classes:
            if cl.var.size == 0:
                continue
            inv, _ = chol_inverse(cl.unpack(cl.bel_lam), self.opt.pivot_tolerance)
            for j, v in enumerate(cl.var):
                out[int(self.vars.keys[v])] = inv[:, :, j].copy()
        return out

    def staleness(self) -> float:
        """Largest distance between a nonlinear factor's linearisation point and the means.

        Tracked for the threshold policy, the one that reads it (under "always", fused
        rank-1 groups relinearise at every update and do not record the points).
        """
        worst = 0.0
        for gs in self.groups:
            if gs.g.linear or gs.g.size == 0:
                continue
            gap = np.abs(self._slot_means(gs, slice(None)) - gs.lin_mean)
            worst = max(worst, float(gap.max()))
        return worst

    def deficient_keys(self) -> list[int]:
        """Keys whose belief precision is singular (no information in some direction)."""
        out = []
        for cl in self.classes:
            cl.mean  # noqa: B018 (solves pending means, which updates ``deficient``)
            out.extend(int(self.vars.keys[v]) for v in cl.var[cl.deficient])
        return out

    def total_error(self) -> float:
        """Factor-graph error ``sum 0.5 e^T Λ e`` (robust: ``rho``) at the current means."""
        total = 0.0
        vals = None
        for gs in self.groups:
            g = gs.g
            if g.size == 0:
                continue
            if g.kind is not None:
                x = self._slot_means(gs, slice(None))
                xs = self._kind_inputs(gs, slice(None), x)
                total += float(g.kind.errors(xs, g.params).sum())
            else:
                if vals is None:
                    vals = self._gtsam_values()
                total += float(sum(f.error(vals) for f in g.factors))
        return total


#: Most factors per block of the message update (a group is split into equal
#: blocks). The binary kernel works on ``(B,)`` rows only (64 KB at 8,192), so the
#: block mainly amortises numpy's per-call overhead; 2,048 was ~1.25x slower.
_BLOCK = 8192

#: Message entries below this fraction of the factor's own block are cancellation noise.
_NOISE = 1e-12


def _affine_blocks(tgt: Array, V: int) -> tuple[int, int, int, int] | None:
    """``(start, n1, n2, stride)`` if ``tgt`` ``(n,)`` is ``start + stride i + k`` for
    ``i < n1, k < n2`` (row-major) with ``n1 stride = V`` and ``start + n2 <= stride``
    (so ``(R, V)`` arrays view it as ``[:, :, start : start + n2]`` of ``(R, n1, stride)``);
    else None."""
    n = tgt.size
    if n == 0:
        return None
    breaks = np.flatnonzero(np.diff(tgt) != 1)
    n2 = int(breaks[0]) + 1 if breaks.size else n
    if n % n2:
        return None
    n1 = n // n2
    stride = int(tgt[n2] - tgt[0]) if n1 > 1 else V
    start = int(tgt[0])
    if stride <= 0 or n1 * stride != V or start + n2 > stride:
        return None
    expect = start + stride * np.arange(n1)[:, None] + np.arange(n2)
    return (start, n1, n2, stride) if np.array_equal(tgt.reshape(n1, n2), expect) else None


def _block_view(a: Array, blocks: tuple[int, int, int, int]) -> Array:
    """The ``(R, n1, n2)`` strided view of ``a`` ``(R, V)`` (contiguous rows) on the
    variables of :func:`_affine_blocks` ``blocks``."""
    start, n1, n2, stride = blocks
    return a.reshape(a.shape[0], n1, stride)[:, :, start : start + n2]


def _scatter_sum(msg: Array, tgt: Array, V: int) -> Array:
    """Messages ``(R, n)`` summed per target variable ``(n,)`` into ``(R, V)``: one
    bincount over (row, variable) pairs sums every row at once."""
    R = msg.shape[0]
    flat = tgt + (V * np.arange(R))[:, None]
    return np.bincount(flat.ravel(), weights=msg.ravel(), minlength=R * V).reshape(R, V)


def _shift_packed(a: Array, dx: Array, full: Array) -> None:
    """``η -= Λ dx`` in place on ``a`` ``(T + d, n)`` (packed precision rows over
    information rows, ``full``: ``(d, d)`` packed index), ``dx`` ``(d, n)``: the
    change of chart of re-centring. Row by row, without unpacking ``Λ``."""
    d = full.shape[0]
    T = a.shape[0] - d
    for i in range(d):
        row = a[T + i]
        for j in range(d):
            row -= a[full[i, j]] * dx[j]


def _shift_columns(a: Array, cols: Array, dx: Array, full: Array) -> None:
    """:func:`_shift_packed` on columns ``cols`` of ``a`` only (``dx`` ``(d, len(cols))``)."""
    if not cols.size:
        return
    sub = np.take(a, cols, axis=1)
    _shift_packed(sub, dx, full)
    d = full.shape[0]
    a[-d:, cols] = sub[-d:]


def _clean(lam: Array, eta: Array, thr: Array, full: Array) -> Array:
    """Zero the cancellation noise of Schur-complement messages, in place.

    A message that should carry no information in some direction comes out of
    the subtraction ``Λ_ss - Λ_sr M⁻¹ Λ_rs`` as rounding noise (~1e-16 of the
    factor's own block ``Λ_ss``), possibly indefinite. Entries of the packed
    ``lam`` ``(T, B)`` with ``|Λ_ij| <= thr`` (``_NOISE`` times the largest entry
    of ``Λ_ss``, kept per factor from its linearisation) are set to zero, and
    ``η`` is zeroed on rows whose precision vanished (``full``: ``(d, d)`` packed
    index), so such a direction carries exactly no information. Returns ``η``.
    """
    np.copyto(lam, 0.0, where=np.abs(lam) <= thr)
    d = full.shape[0]
    diag = lam[full[np.arange(d), np.arange(d)]]
    if not diag.all():  # a row can only be all zero where its diagonal is
        dead = ~np.any(lam[full] != 0.0, axis=1)  # (d, B)
        eta = np.where(dead, 0.0, eta)
    return eta


@functools.cache
def _support_index(d: int, support: tuple[int, ...]) -> tuple[Array, Array, Array]:
    """For packed ``(d, d)`` matrices and a coordinate ``support``: the packed rows of the
    support block, its ``(k, k)`` packed index into those rows, the coordinates off it."""
    full = tri_index(d)[2]
    sup = np.asarray(support, dtype=np.int64)
    sub = full[np.ix_(sup, sup)]
    rows = np.unique(sub)
    return rows, np.searchsorted(rows, sub), np.setdiff1d(np.arange(d), sup)


def _clean_support(lam: Array, eta: Array, thr: Array, full: Array, support: Array) -> Array:
    """:func:`_clean` for a message that is exactly zero off ``support`` (the coordinates
    a rank-1 potential touches): the support block is cleaned as a message of its own,
    and ``η`` is zero off it (as :func:`_clean` makes it there: no precision)."""
    rows, sub, off = _support_index(full.shape[0], tuple(int(i) for i in support))
    block = lam[rows]
    eta_s = _clean(block, eta[support], thr, sub)
    lam[rows] = block
    eta[support] = eta_s
    if off.size:
        eta[off] = 0.0
    return eta
