"""The GBP engine's coordinator: one iteration, state access, and the public API.

:class:`GBPEngine` owns the storage (:mod:`~gbp_gtsam.solvers.engine.state`) and runs
an iteration by handing each updating group to its update path
(:mod:`~gbp_gtsam.solvers.engine.updates`), then summing beliefs
(:mod:`~gbp_gtsam.solvers.engine.beliefs`).
"""

# long module: GBPEngine's public API (the methods drivers call to read and edit its state) is
# one class; each iteration step already lives in its own module.

from __future__ import annotations

import types
import weakref
from collections.abc import Mapping
from typing import Any

import gtsam
import numpy as np

from gbp_gtsam import lie
from gbp_gtsam.gaussian import chol_inverse, tri_index
from gbp_gtsam.solvers.engine import beliefs, receive
from gbp_gtsam.solvers.engine import recentre as _recentre
from gbp_gtsam.solvers.engine.layout import affine_blocks
from gbp_gtsam.solvers.engine.linearize import linearize_rows
from gbp_gtsam.solvers.engine.noise import noise_levels
from gbp_gtsam.solvers.engine.options import EngineOptions
from gbp_gtsam.solvers.engine.state import GroupState, SlotLayout, VariableClass, mark_sent
from gbp_gtsam.solvers.engine.types import (
    AnyArray,
    BoolArray,
    FloatArray,
    Incoming,
    IntArray,
    RefreshMap,
    Rows,
)
from gbp_gtsam.solvers.engine.updates import fused_rank1, generic, pair
from gbp_gtsam.solvers.graph import FactorGroup, Variables, _subset

#: A group named by its index in ``engine.groups`` (negative: from the end) or its label.
GroupRef = int | str


class GBPEngine:
    """Batched GBP over :class:`Variables` and :class:`FactorGroup` s.

    Layout: every batch is stored with the batch axis *last* (see
    :mod:`gbp_gtsam.gaussian`). Variables are grouped by tangent dimension into
    *classes* (``classes``, :class:`~gbp_gtsam.solvers.engine.state.VariableClass`);
    each class owns the beliefs of its variables and every message that flows into
    them: ``msg`` (factor → variable messages, one per (factor, slot)) and ``inc``
    (the variable → factor messages each factor last received, kept when a factor
    does not refresh them, e.g. a robot whose radio is off). ``groups`` holds one
    :class:`~gbp_gtsam.solvers.engine.state.GroupState` per factor group.

    Vector variables use absolute coordinates; manifold variables (Pose2, Rot3, ...)
    use tangent coordinates at an origin that is moved to the current mean before
    every iteration (:meth:`recentre`). The origins of Rot2, Pose2, Rot3 and Pose3
    variables are batched numpy arrays (:mod:`gbp_gtsam.lie`), which factor kinds
    read directly; other manifold types keep a ``gtsam.Values``.
    """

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
        self.classes: list[VariableClass] = []
        self._cls_of_dim: dict[int, int] = {}
        self.loc: IntArray = np.zeros(len(variables.dims), dtype=np.int64)
        self.cls_of_var: IntArray = np.zeros(len(variables.dims), dtype=np.int64)
        self._make_classes(variables)
        self.groups: list[GroupState] = [GroupState(g, self._cls_of_dim) for g in groups]
        for gs in self.groups:
            gs.damping = self._damping_of(gs.g)
        self._layout()
        self.manifold: IntArray = np.flatnonzero(~np.asarray(variables.vector, dtype=bool))
        self._make_origins(variables)
        self.iteration = 0
        #: record, per group, which factors had their update in each iteration (after
        #: dropout; a factor that decided to skip still had its update) in ``last_update``
        self.track_updates = False
        self.last_update: dict[int, BoolArray] = {}
        self.lam_change = 0.0
        self._values_cache: gtsam.Values | None = None

    def _make_classes(self, variables: Variables) -> None:
        """One :class:`VariableClass` per tangent dimension, means from ``variables``."""
        dims = variables.dims
        start: Any = variables.start
        vector = np.asarray(variables.vector, dtype=bool)
        for d in np.unique(np.asarray(dims, dtype=np.int64)).tolist():
            ids = np.flatnonzero(dims == d)
            self._cls_of_dim[d] = len(self.classes)
            self.loc[ids] = np.arange(ids.size)
            self.cls_of_var[ids] = len(self.classes)
            if isinstance(start, np.ndarray) and start.ndim == 2:  # (V, d) rows
                mean = np.ascontiguousarray(np.take(start, ids, axis=0).T, dtype=float)
            else:
                mean = np.stack([start[i] for i in ids], axis=1)
            iu, ju, full = tri_index(d)
            V = ids.size
            self.classes.append(
                VariableClass(
                    d,
                    ids,
                    mean,
                    iu,
                    ju,
                    full,
                    deficient=np.ones(V, dtype=bool),  # no information yet
                    pending=np.zeros(V, dtype=bool),
                    man=np.flatnonzero(~vector[ids]),
                    resolve=(weakref.ref(self), len(self.classes)),
                )
            )

    def _make_origins(self, variables: Variables) -> None:
        """Origins of manifold variables: batched arrays per Lie group, per variable its
        row (``lie_pos``); any other manifold type in a gtsam.Values (``origins``)."""
        space = np.asarray(variables.space, dtype=object)
        self.space = space
        self.lie: dict[str, list[Any]] = {}
        self.lie_pos: IntArray = np.full(len(variables.dims), -1, dtype=np.int64)
        for name, group in lie.GROUPS.items():
            ids = np.flatnonzero(space == name)
            if ids.size:
                self.lie[name] = [ids, group.read(variables.origins, variables.keys[ids].tolist())]
                self.lie_pos[ids] = np.arange(ids.size)
        self.other: IntArray = np.flatnonzero(space == lie.OTHER)
        self.origins: gtsam.Values = (
            _subset(variables.origins, [int(variables.keys[i]) for i in self.other])
            if self.other.size
            else gtsam.Values()
        )

    def _damping_of(self, group: FactorGroup) -> float:
        """The message damping of ``group``: its own, else the engine's."""
        return float(self.opt.damping if group.damping is None else group.damping)

    def _slot_layout(self, gs: GroupState) -> list[SlotLayout]:
        """Per slot of ``gs``: local targets, echo slot and row, whether every echo is
        the message's own index."""
        g = gs.g
        assert g.echo is not None
        a = len(g.dims)
        lay = []
        for s, d in enumerate(g.dims):
            flat = g.echo[:, s]
            eslot, erow = flat % a, flat // a
            if np.any(np.asarray(g.dims)[eslot] != d):
                raise ValueError(f"group {g.label}: echo points to a slot of another dimension")
            own = bool(np.array_equal(eslot, np.full(g.size, s))) and bool(
                np.array_equal(erow, np.arange(g.size))
            )
            lay.append((self.loc[g.var[:, s]], eslot, erow, own))
        return lay

    def _layout(self) -> None:
        """Place every group's messages in its classes' arrays (offsets, targets, echo
        indices) and allocate the message arrays (zero)."""
        counts = [0] * len(self.classes)
        targets: list[list[IntArray]] = [[] for _ in self.classes]
        echoes: list[list[IntArray]] = [[] for _ in self.classes]
        for gs in self.groups:
            g = gs.g
            offs = []
            for d in g.dims:
                c = self._cls_of_dim[d]
                offs.append(counts[c])
                counts[c] += g.size
            gs.off = offs
            if gs.layout is None:  # per slot: local targets, echo slot and row
                gs.layout = self._slot_layout(gs)
                gs.echo_self = [x[3] for x in gs.layout]
                gs.blocks = [
                    affine_blocks(x[0], self.classes[self._cls_of_dim[d]].var.size)
                    for x, d in zip(gs.layout, g.dims, strict=True)
                ]
            for s, d in enumerate(g.dims):
                c = self._cls_of_dim[d]
                tgt, eslot, erow, own = gs.layout[s]
                targets[c].append(tgt)
                echoes[c].append(erow + offs[s] if own else np.asarray(offs)[eslot] + erow)
        for c, cl in enumerate(self.classes):
            N = counts[c]
            cl.part = {gi: None for gi, gs in enumerate(self.groups) if c in gs.cls}
            cl.target = np.concatenate(targets[c]) if targets[c] else np.zeros(0, np.int64)
            cl.echo = np.concatenate(echoes[c]) if echoes[c] else np.zeros(0, np.int64)
            cl.echo_is_self = bool(np.array_equal(cl.echo, np.arange(N)))
            R = cl.T + cl.d
            cl.set_messages(np.zeros((R, N)), np.zeros((R, N)))

    # -- groups: naming, parameters, redefinition ---------------------------------------
    def group_index(self, group: GroupRef) -> int:
        """The index in ``groups`` of ``group``: an index (negative counts from the end)
        or a label (:attr:`FactorGroup.label`, which must name exactly one group)."""
        n = len(self.groups)
        if isinstance(group, str):
            hits = [i for i, gs in enumerate(self.groups) if gs.g.label == group]
            if len(hits) != 1:
                labels = sorted({gs.g.label for gs in self.groups})
                what = "no group" if not hits else f"{len(hits)} groups"
                raise KeyError(f"{what} labelled {group!r}; the labels are {labels}")
            return hits[0]
        i = int(group)
        if not -n <= i < n:
            raise IndexError(f"group index {i} out of range for {n} groups")
        return i % n

    def group(self, group: GroupRef) -> GroupState:
        """The state of ``group`` (index or label, see :meth:`group_index`)."""
        return self.groups[self.group_index(group)]

    def group_params(self, group: GroupRef) -> Mapping[str, AnyArray]:
        """The per-factor parameters ``(B, ...)`` of ``group`` (index or label), read-only
        (the arrays are the group's own: write through :meth:`set_group_params`)."""
        return types.MappingProxyType(self.group(group).params)

    def set_group_params(
        self, group: GroupRef, rows: AnyArray | None = None, **values: AnyArray
    ) -> None:
        """Write parameters of factors ``rows`` (default: all) of ``group``, in place:
        e.g. ``set_group_params("pose", target=targets)``. Each value has the shape of
        the parameter's rows (``(n, ...)``, or broadcastable to it). The factors use
        them from their next linearization (a linear group's loaded potentials are not
        recomputed: see :meth:`load_potentials`)."""
        gs = self.group(group)
        params = gs.params
        for name, value in values.items():
            if name not in params:
                raise KeyError(
                    f"group {gs.g.label} has no parameter {name!r}; it has {sorted(params)}"
                )
            arr = params[name]
            sel: Any = slice(None) if rows is None else np.asarray(rows, dtype=np.int64)
            want = arr[sel].shape
            got = np.shape(value)
            try:
                np.broadcast_shapes(got, want)
            except ValueError:
                raise ValueError(
                    f"group {gs.g.label}: parameter {name!r} of shape {got} for rows of "
                    f"shape {want}"
                ) from None
            arr[sel] = value

    def set_group_rows(
        self,
        group: GroupRef,
        rows: AnyArray,
        var: AnyArray,
        send: AnyArray,
        echo: AnyArray,
        params: Mapping[str, AnyArray],
    ) -> None:
        """Redefine factors ``rows`` of ``group`` (index or label) in place (e.g. a
        planner's inter-robot copies as pairs of robots come and go): ``var`` ``(n, a)``
        variable indices, ``send`` ``(n, a)``, ``echo`` ``(n, a)`` group-local flat
        indices and per-instance ``params``. Their messages, incoming messages and state
        restart from zero, as new factors; every other factor keeps its own. Beliefs
        are stale until :meth:`refresh_beliefs`.
        """
        gi = self.group_index(group)
        gs = self.groups[gi]
        g = gs.g
        a = len(g.dims)
        rows = np.asarray(rows, dtype=np.int64)
        var = np.asarray(var, dtype=np.int64).reshape(rows.size, a)
        echo = np.asarray(echo, dtype=np.int64).reshape(rows.size, a)
        send = np.asarray(send, dtype=bool).reshape(rows.size, a)
        eslot = echo % a
        if np.any(np.asarray(g.dims)[eslot] != np.asarray(g.dims)[None, :]):
            raise ValueError(f"group {g.label}: echo points to a slot of another dimension")
        assert g.echo is not None
        g.var[rows] = var
        gs.send[rows] = send
        g.echo[rows] = echo
        for k, v in params.items():
            gs.params[k][rows] = v
        self._reset_rows(gi, gs, rows, var, echo, eslot)
        for s in range(a):
            gs.sends[s] = gs.sends[s] or bool(send[:, s].any())  # True is always safe
        gs.update_needs_inc()
        gs.layout = None
        gs.blocks = [None] * a  # (recomputed with the next layout)
        gs.pair_P = None
        gs.sent[rows] = False
        gs.silent[rows] = 0
        gs.active[rows] = False
        gs.linearized[rows] = False
        self._values_cache = None

    def _reset_rows(
        self,
        gi: int,
        gs: GroupState,
        rows: IntArray,
        var: IntArray,
        echo: IntArray,
        eslot: IntArray,
    ) -> None:
        """The class-side part of :meth:`set_group_rows`: targets, echoes, zero messages;
        flags stay True only while they hold (False is always safe: the general path)."""
        a = len(gs.g.dims)
        offs = np.asarray(gs.off)
        own = rows[:, None] * a + np.arange(a)  # each message's own flat index
        for s, c in enumerate(gs.cls):
            cl = self.classes[c]
            idx = gs.off[s] + rows
            cl.target[idx] = self.loc[var[:, s]]
            cl.echo[idx] = offs[eslot[:, s]] + echo[:, s] // a
            cl.msg[:, idx] = 0.0
            cl.inc[:, idx] = 0.0
            if cl.echo_is_self:
                cl.echo_is_self = bool(np.array_equal(cl.echo[idx], idx))
            if gi in cl.part:
                cl.part[gi] = None
        for s in range(a):
            if gs.echo_self[s]:
                gs.echo_self[s] = bool(np.array_equal(echo[:, s], own[:, s]))
            if gs.unique_slot[s]:
                gs.unique_slot[s] = bool(np.bincount(gs.g.var[:, s]).max() <= 1)

    def replace_group(
        self, group: GroupRef, new: FactorGroup
    ) -> tuple[GroupState, list[tuple[FloatArray, FloatArray]]]:
        """Swap ``group`` (index or label) for ``new`` (e.g. a planner's inter-robot
        factors, which change every timestep); every other group keeps its potentials
        and messages.

        The new group starts unlinearized, with zero messages, as in a new engine
        (``sent`` and ``active`` True until it first updates). Beliefs are stale until
        :meth:`refresh_beliefs`. Returns the old group's state and, per class, its old
        ``(msg, inc)`` arrays, for a caller that carries messages over (the old
        group's slot ``s`` messages are columns ``off[s] : off[s] + size``).
        """
        gi = self.group_index(group)
        old_gs = self.groups[gi]
        old = [(cl.msg, cl.inc) for cl in self.classes]
        kept = [(j, gs, list(gs.off)) for j, gs in enumerate(self.groups) if j != gi]
        parts = [dict(cl.part) for cl in self.classes]
        self.groups[gi] = GroupState(new, self._cls_of_dim)
        self.groups[gi].damping = self._damping_of(new)
        self._layout()
        for _j, gs, offs in kept:
            B = gs.g.size
            for s, c in enumerate(gs.cls):
                cl, (msg, inc) = self.classes[c], old[c]
                cols = slice(gs.off[s], gs.off[s] + B)
                cl.msg[:, cols] = msg[:, offs[s] : offs[s] + B]
                cl.inc[:, cols] = inc[:, offs[s] : offs[s] + B]
        for cl, part in zip(self.classes, parts, strict=True):
            for j in cl.part:
                if j != gi:
                    cl.part[j] = part.get(j)
        self._values_cache = None
        return old_gs, old

    # -- receptions ---------------------------------------------------------------------
    def refresh_incoming(
        self,
        group: GroupRef,
        rows: AnyArray | None = None,
        refresh: RefreshMap = None,
        store: bool = True,
    ) -> dict[int, Incoming]:
        """Receive now: the variable → factor messages of factors ``rows`` (default all)
        of ``group`` (index or label), formed from the current beliefs (belief minus the
        echo message) and stored as their incoming messages (``store``), except where
        ``refresh`` (per class an ``(N_c,)`` mask, as :meth:`iterate`) is False. E.g. a
        planner's copies that must hear their neighbours before a twin's message
        changes. Returns, per slot whose incoming messages are used, the packed
        ``(Λ (T, n), η (d, n))``."""
        gs = self.group(group)
        r = None if rows is None else np.asarray(rows, dtype=np.int64)
        return receive.refresh_incoming(self, gs, r, refresh, store)

    def incoming(self, group: GroupRef, slot: int, rows: AnyArray | None = None) -> FloatArray:
        """What factors ``rows`` (default all) of ``group`` last received on ``slot``:
        their incoming messages ``(T + d, n)`` (packed precision rows, then information
        rows), a copy."""
        _, cl, idx = self._columns(group, slot, rows)
        out: FloatArray = np.take(cl.inc, idx, axis=1)
        return out

    def set_incoming(
        self, group: GroupRef, slot: int, rows: AnyArray, messages: FloatArray
    ) -> None:
        """Keep a reception: set the incoming messages ``(T + d, n)`` of factors ``rows``
        of ``group`` on ``slot`` (e.g. what a planner's copy heard before its radio link
        went down). A factor uses them while :meth:`iterate`'s ``refresh`` leaves them
        stale; a refreshed one overwrites them (dropping a reception:
        :meth:`iterate` with ``keep_incoming=False``)."""
        cl, idx, msgs = self._message_columns(group, slot, rows, messages, "incoming messages")
        cl.inc[:, idx] = msgs

    def _columns(
        self, group: GroupRef, slot: int, rows: AnyArray | None
    ) -> tuple[GroupState, VariableClass, IntArray]:
        """The group, the class of its ``slot`` and the class columns of that slot's
        messages of factors ``rows`` (default all). Rows outside the group are refused:
        their columns would be another group's messages."""
        gs = self.group(group)
        n_slots = len(gs.g.dims)
        if not 0 <= slot < n_slots:
            raise IndexError(f"group {gs.g.label}: slot {slot} out of range [0, {n_slots})")
        cl = self.classes[gs.cls[slot]]
        B = gs.g.size
        r = np.arange(B) if rows is None else np.asarray(rows, dtype=np.int64).reshape(-1)
        if r.size and (r.min() < 0 or r.max() >= B):
            raise IndexError(
                f"group {gs.g.label}: rows must be in [0, {B}), got {r.min()}..{r.max()}"
            )
        idx: IntArray = gs.off[slot] + r
        return gs, cl, idx

    def _message_columns(
        self, group: GroupRef, slot: int, rows: AnyArray, messages: FloatArray, what: str
    ) -> tuple[VariableClass, IntArray, FloatArray]:
        """:meth:`_columns` of factors ``rows`` and ``messages`` checked to be
        ``(T + d, n)``."""
        gs, cl, idx = self._columns(group, slot, rows)
        msgs = np.asarray(messages, dtype=float)
        if msgs.shape != (cl.T + cl.d, idx.size):
            raise ValueError(
                f"group {gs.g.label} slot {slot}: {what} of shape {msgs.shape}, "
                f"expected {(cl.T + cl.d, idx.size)}"
            )
        return cl, idx, msgs

    # -- outgoing messages --------------------------------------------------------------
    def messages(self, group: GroupRef, slot: int, rows: AnyArray | None = None) -> FloatArray:
        """The messages factors ``rows`` (default all) of ``group`` last sent on ``slot``:
        ``(T + d, n)`` (packed precision rows, then information rows), a copy."""
        _, cl, idx = self._columns(group, slot, rows)
        out: FloatArray = np.take(cl.msg, idx, axis=1)
        return out

    def set_messages(
        self, group: GroupRef, slot: int, rows: AnyArray, messages: FloatArray
    ) -> None:
        """Set the messages ``(T + d, n)`` that factors ``rows`` of ``group`` send on
        ``slot`` (e.g. carried over from another engine, or a unary factor's fixed
        potential). The beliefs are not re-summed: call :meth:`refresh_beliefs` after the
        edits (the messages of a factor that has not sent are zero: see
        :attr:`GroupState.sent`)."""
        cl, idx, msgs = self._message_columns(group, slot, rows, messages, "messages")
        cl.msg[:, idx] = msgs
        self._values_cache = None

    def set_means(self, ids: AnyArray, means: FloatArray) -> None:
        """Set the means ``(n, d)`` of vector variables ``ids`` (one class, e.g. a
        planner's new linearisation points); their pending mean solves are dropped."""
        idx = np.asarray(ids, dtype=np.int64).reshape(-1)
        vals = np.asarray(means, dtype=float)
        if idx.size == 0:
            return
        V = self.cls_of_var.size
        if idx.min() < 0 or idx.max() >= V:
            raise IndexError(f"set_means: variable ids must be in [0, {V}), got {idx.tolist()}")
        c = int(self.cls_of_var[idx[0]])
        if np.any(self.cls_of_var[idx] != c):
            raise ValueError("set_means: the variables must share one tangent dimension")
        if not np.all(np.asarray(self.vars.vector, dtype=bool)[idx]):
            raise ValueError("set_means: only vector variables (Lie-group means are tangents)")
        cl = self.classes[c]
        if vals.shape != (idx.size, cl.d):
            raise ValueError(f"set_means: means of shape {vals.shape}, expected {(idx.size, cl.d)}")
        loc = self.loc[idx]
        # written over any pending solve of these variables (the others keep theirs)
        cl._mean[:, loc] = vals.T
        cl.pending[loc] = False
        self._values_cache = None

    # -- state access ------------------------------------------------------------------
    def mean_of(self, i: int) -> FloatArray:
        """Tangent-space mean ``(d,)`` of variable ``i`` (absolute for vectors)."""
        cl = self.classes[self.cls_of_var[i]]
        out: FloatArray = cl.mean[:, self.loc[i]].copy()
        return out

    def _means_per_slot(self, gs: GroupState, rows: Rows) -> list[FloatArray]:
        """Per slot, the means ``(d_s, b)`` of the variables of ``rows`` of a group."""
        return [
            np.take(self.classes[c].mean, self.loc[gs.g.var[rows, s]], axis=1)
            for s, c in enumerate(gs.cls)
        ]

    def _slot_means(self, gs: GroupState, rows: Rows) -> FloatArray:
        """Stacked means ``(D, b)`` of the variables of ``rows`` of a group."""
        parts = self._means_per_slot(gs, rows)
        return np.concatenate(parts, axis=0) if len(parts) > 1 else parts[0]

    def _lie_values(
        self, name: str, ids: IntArray, tangent: FloatArray | None = None
    ) -> FloatArray:
        """Values ``(n, *shape)`` of variables ``ids`` of Lie group ``name``: their origins
        retracted by ``tangent`` ``(n, d)`` (default: their means)."""
        group = lie.GROUPS[name]
        origin: FloatArray = self.lie[name][1][self.lie_pos[ids]]
        if tangent is None and ids.size:  # (a group's variables share one class)
            cl = self.classes[self.cls_of_var[ids[0]]]
            tangent = np.take(cl.mean, self.loc[ids], axis=1).T
        if tangent is None or not np.any(tangent):
            return origin
        out: FloatArray = group.retract(origin, tangent)
        return out

    def _kind_inputs(self, gs: GroupState, rows: Rows, x: FloatArray) -> list[FloatArray]:
        """A kind group's per-slot inputs for ``rows`` given their stacked means ``x``
        ``(D, b)``: vectors ``(b, d)``, Lie-group values ``(b, *shape)``."""
        xs = []
        for s, space in enumerate(gs.kind.spaces):
            xm = np.ascontiguousarray(x[gs.slot_idx[s]].T)
            if space == lie.VECTOR:
                xs.append(xm)
            else:
                xs.append(self._lie_values(space, gs.g.var[rows, s], xm))
        return xs

    def values(self) -> gtsam.Values:
        """The current means as ``gtsam.Values``."""
        if self.other.size:
            delta = gtsam.VectorValues()
            for i in self.other:
                delta.insert(int(self.vars.keys[i]), self.mean_of(int(i)))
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

    def _gtsam_values(self) -> gtsam.Values:
        if self._values_cache is None:
            self._values_cache = self.values()
        return self._values_cache

    # -- manifold re-centring ----------------------------------------------------------
    def recentre(self) -> None:
        """Move manifold origins to the current means and shift every message on them
        (see :mod:`gbp_gtsam.solvers.engine.recentre`)."""
        _recentre.recentre(self)

    # -- linearization -----------------------------------------------------------------
    def _linearize(self, gs: GroupState, rows: IntArray) -> None:
        """Linearize factors ``rows`` of ``gs`` (see
        :func:`~gbp_gtsam.solvers.engine.linearize.linearize_rows`)."""
        linearize_rows(self, gs, rows)

    def relinearize(self, groups: list[int] | None = None) -> None:
        """Linearize every factor of the nonlinear groups (default: all groups; else the
        indices ``groups``) at the current means now, whatever the policy (linear groups
        keep their potentials once they have them)."""
        for gi in range(len(self.groups)) if groups is None else groups:
            gs = self.groups[gi]
            if gs.g.size and not (gs.g.linear and gs.linearized.all()):
                self._linearize(gs, np.arange(gs.g.size))

    def load_potentials(
        self,
        group: GroupRef,
        lam: FloatArray,
        eta: FloatArray,
        noise: list[FloatArray] | None = None,
    ) -> None:
        """Set the potentials of linear ``group`` (index or label) as if it had been
        linearized.

        For callers that already know them (e.g. a planner rebuilding an engine whose
        linear factors are the same every timestep). ``lam`` ``(D, D, B)``, ``eta``
        ``(D, B)``; ``noise``: per slot the ``(B,)`` cancellation-noise levels
        (default: :func:`~gbp_gtsam.solvers.engine.noise.noise_levels` of ``lam``, as
        linearization computes them). The group must be linear (its potential does not
        depend on the means).
        """
        gs = self.group(group)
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
        gs.noise = list(noise) if noise is not None else noise_levels(lam, gs.g.dims)
        gs.active[:] = True
        gs.linearized[:] = True
        gs.lin_mean = self._slot_means(gs, slice(None))

    # -- one iteration -----------------------------------------------------------------
    def iterate(
        self,
        update: Mapping[int, AnyArray] | None = None,
        refresh: RefreshMap = None,
        relinearize_all: bool = False,
        receive_all: bool = True,
        means: bool = True,
        keep_incoming: bool = True,
        recentre: bool = True,
    ) -> float | None:
        """Run one GBP iteration; returns the largest change of any mean.

        Args:
            update: per group index, a ``(B,)`` bool mask of the factors that
                update their outgoing messages (default: all).
            refresh: per class index, an ``(N_c,)`` bool mask of the variable →
                factor messages that are refreshed (default: all; False keeps
                the stale message, e.g. across a failed radio link).
            relinearize_all: relinearize every updated nonlinear factor this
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
                False lets a fused rank-1 group skip the stores (drops the
                receptions): for a caller that never reads a received message in a
                later iteration (every update receives first, and its last iteration
                keeps them), e.g. a planner's inter-robot copies within a timestep.
            recentre: move the manifold origins to the means first (default). False
                keeps every chart where it is, so that potentials that are not
                relinearized stay an exact linear model in fixed coordinates (a linear
                solve inside an outer Gauss–Newton loop, :mod:`~gbp_gtsam.solvers.outer`).
        """
        # Which update path runs when (per group, in order; see updates/__init__.py):
        # * updates/fused_rank1.py: a nonlinear binary scalar-residual kind on vectors
        #   that overrides rank1_potentials, relinearized at every update: relinearize,
        #   receive and send in one pass (kernel: updates/support.py);
        # * updates/pair.py (step): a linearized linear binary group on one class
        #   updating as a whole, undamped, nothing held stale: one gather, one kernel;
        # * otherwise: linearize what is due (linearize.py), receive (receive.py), then
        #   updates/generic.py, whose per-slot kernel is the pair kernel (binary, one
        #   class, dense potentials), updates/rank1.py (potentials kept as v vᵀ), the
        #   dense binary Schur complement, or the n-ary joint.
        # Then beliefs and means (beliefs.py).
        self.iteration += 1
        if recentre:
            self.recentre()
        self.last_update = {}
        for gi, gs in enumerate(self.groups):
            upd = self._update_mask(gi, gs, update)
            if upd is None:
                continue
            if fused_rank1.applies(self, gs, relinearize_all):
                self._fused_rank1_step(gi, gs, upd, refresh, receive_all, keep_incoming)
            elif pair.applies(gs, upd, refresh):
                self._linear_pair_step(gs)
                self.classes[gs.cls[0]].part[gi] = None
            else:
                self._generic_step(gi, gs, upd, refresh, relinearize_all, receive_all)
        change = 0.0
        self.lam_change = 0.0
        for c in range(len(self.classes)):
            change = max(change, self._update_beliefs(c, means))
        self._values_cache = None
        return change if means else None

    def _update_mask(
        self, gi: int, gs: GroupState, update: Mapping[int, AnyArray] | None
    ) -> BoolArray | None:
        """The ``(B,)`` mask of the factors of group ``gi`` that update this iteration
        (after dropout), or None when none does."""
        B = gs.g.size
        if B == 0:
            return None
        mask = None if update is None else update.get(gi)
        if mask is None:
            upd = np.ones(B, dtype=bool)
        else:
            upd = np.asarray(mask, dtype=bool).copy()
        if self.opt.dropout > 0.0:
            upd &= self.rng.random(B) >= self.opt.dropout
        if self.track_updates:
            self.last_update[gi] = upd.copy()
        return upd if np.count_nonzero(upd) else None

    def _fused_rank1_step(
        self,
        gi: int,
        gs: GroupState,
        upd: BoolArray,
        refresh: RefreshMap,
        receive_all: bool,
        keep_incoming: bool,
    ) -> None:
        """The fused rank-1 path, and the group's fresh per-variable sums."""
        changed, parts = fused_rank1.step(self, gs, upd, refresh, receive_all, keep_incoming)
        if changed:
            for c in set(gs.cls):
                self.classes[c].part[gi] = None if parts is None else parts.get(c)
                self.classes[c].dirty = True

    def _linear_pair_step(self, gs: GroupState) -> None:
        """The linear pair path (see :func:`~gbp_gtsam.solvers.engine.updates.pair.step`)."""
        pair.step(self, gs)

    def _generic_step(
        self,
        gi: int,
        gs: GroupState,
        upd: BoolArray,
        refresh: RefreshMap,
        relinearize_all: bool,
        receive_all: bool,
    ) -> None:
        """Linearize what is due, receive, send by the generic update, and bring the
        group's per-variable sums up to date (or mark them stale)."""
        need = upd & ~gs.linearized
        if not gs.g.linear and self.opt.relinearize != "never":
            if self.opt.relinearize == "always" or relinearize_all:
                need |= upd
            else:
                moved = np.abs(self._slot_means(gs, slice(None)) - gs.lin_mean).max(0)
                need |= upd & (moved > self.opt.relinearize_threshold)
        if need.any():
            self._linearize(gs, np.flatnonzero(need))
        # every updating factor receives (a robot hears its neighbours even while
        # their factor is skipped), but a skipped factor whose message is already
        # zero has nothing to send
        if receive_all:
            receive.refresh_incoming(self, gs, None if upd.all() else np.flatnonzero(upd), refresh)
        upd &= gs.active | gs.sent
        if not upd.any():
            return
        if not receive_all:
            receive.refresh_incoming(self, gs, None if upd.all() else np.flatnonzero(upd), refresh)
        rows = None if upd.all() else np.flatnonzero(upd)
        # few rows update (a sparse schedule): their message changes are added to the
        # group's per-variable sums instead of re-summing the whole group
        old = beliefs.old_messages(self, gi, rows)
        self._update_messages(gs, rows)
        mark_sent(gs, np.flatnonzero(upd), gs.active[upd])
        if old is None or rows is None:
            for c in set(gs.cls):
                self.classes[c].part[gi] = None
        else:
            beliefs.add_message_changes(self, gi, rows, old)

    def _update_messages(self, gs: GroupState, rows: IntArray | None) -> None:
        """The generic update of ``rows`` (None: all), see
        :func:`~gbp_gtsam.solvers.engine.updates.generic.update_messages`."""
        generic.update_messages(self, gs, rows)

    def _update_beliefs(self, c: int, means: bool = True) -> float:
        """Beliefs (and means) of class ``c``, see
        :func:`~gbp_gtsam.solvers.engine.beliefs.update_beliefs`."""
        return beliefs.update_beliefs(self, c, means)

    def _solve_means(self, c: int) -> float:
        """Newton step of the pending means of class ``c``, see
        :func:`~gbp_gtsam.solvers.engine.beliefs.solve_means`."""
        return beliefs.solve_means(self, c)

    def restart(self, start: FloatArray) -> None:
        """Put a single-class engine back to the state it was built in, at means ``start``
        ``(V, d)``: zero messages and beliefs, every belief without information, every
        factor as built (may hold a message, none silent), the iteration count at 0. The
        potentials and group parameters are kept (set them again if they change)."""
        if len(self.classes) != 1:
            n = len(self.classes)
            raise ValueError(f"restart needs one variable class; this engine has {n}")
        cl = self.classes[0]
        if np.shape(start) != (cl.var.size, cl.d):
            raise ValueError(
                f"restart: start has shape {np.shape(start)}; expected ({cl.var.size}, {cl.d}) "
                "(one row per variable)"
            )
        cl.msg[:] = 0.0
        cl.inc[:] = 0.0
        cl.set_bel(np.zeros_like(cl.bel))
        cl.mean = np.ascontiguousarray(start.T, dtype=float)
        cl.deficient = np.ones(cl.var.size, dtype=bool)
        cl.pending = np.zeros(cl.var.size, dtype=bool)
        cl.dirty = False
        for gs in self.groups:
            gs.sent[:] = True
            gs.silent[:] = 0
        self.iteration = 0
        self.lam_change = 0.0

    def refresh_beliefs(self, means: bool = True, groups: list[int] | None = None) -> float | None:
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
    def covariances(self) -> dict[int, FloatArray]:
        """Marginal covariance ``(d, d)`` per key, from the current beliefs."""
        out: dict[int, FloatArray] = {}
        for cl in self.classes:
            if cl.var.size == 0:
                continue
            inv, _ = chol_inverse(cl.unpack(cl.bel_lam), self.opt.pivot_tolerance)
            for j, v in enumerate(cl.var):
                out[int(self.vars.keys[v])] = inv[:, :, j].copy()
        return out

    def staleness(self) -> float:
        """Largest distance between a nonlinear factor's linearization point and the means.

        Tracked for the threshold policy, the one that reads it (under "always", fused
        rank-1 groups relinearize at every update and do not record the points).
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
        out: list[int] = []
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
                total += float(g.kind.errors(xs, gs.params).sum())
            else:
                assert g.factors is not None
                if vals is None:
                    vals = self._gtsam_values()
                total += float(sum(f.error(vals) for f in g.factors))
        return total
