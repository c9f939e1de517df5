"""The engine's storage: variable classes (beliefs, messages) and group states.

Variables are grouped by tangent dimension ``d`` into *classes*; each class owns the
beliefs of its variables and every message that flows into them. A factor group's
state holds its potentials and says where its messages live in the classes' arrays.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from gbp_gtsam.solvers.engine.layout import Blocks
from gbp_gtsam.solvers.engine.types import BoolArray, FloatArray, IntArray
from gbp_gtsam.solvers.graph import FactorGroup

if TYPE_CHECKING:
    from gbp_gtsam.factors.kind import FactorKind
    from gbp_gtsam.solvers.engine.coordinator import GBPEngine

#: Per slot of a group: its messages' local targets, echo slot, echo row, and whether
#: every echo is the message's own index.
SlotLayout = tuple[IntArray, IntArray, IntArray, bool]


@dataclass
class VariableClass:
    """Variables of one tangent dimension ``d`` and the messages into them.

    Precisions are symmetric and stored *packed*: the ``T = d (d + 1) / 2``
    upper-triangle entries (:func:`gbp_gtsam.gaussian.tri_index` order), ``(T, n)``;
    ``lam[full]`` is the ``(d, d, n)`` matrix. Beliefs, messages and incoming messages
    are each one ``(T + d, n)`` array (``bel``, ``msg``, ``inc``: precision rows, then
    information rows) so that a gather or a sum moves both at once; ``*_lam`` and
    ``*_eta`` are views of its two parts (set with :meth:`set_bel`, :meth:`set_messages`).
    """

    d: int
    var: IntArray  # (V_c,) global variable ids
    _mean: FloatArray  # (d, V_c), see ``mean``
    iu: IntArray  # (T,) row of each packed entry
    ju: IntArray  # (T,) column of each packed entry
    full: IntArray  # (d, d) packed index of each full entry
    #: (V_c,) bool: belief singular at the last update
    deficient: BoolArray
    #: (V_c,) bool: beliefs changed since the means were last solved (see ``mean``)
    pending: BoolArray
    #: local indices of the class's manifold variables (re-centred each iteration)
    man: IntArray
    #: ``(weakref to the engine, class index)``: who solves the pending means
    resolve: tuple[weakref.ReferenceType[GBPEngine], int] | None = None

    def __post_init__(self) -> None:
        V = self.var.size
        self.set_bel(np.zeros((self.T + self.d, V)))
        self.target: IntArray = np.zeros(0, np.int64)  # (N_c,) local variable per message
        #: (N_c,) message subtracted to form the variable -> factor message
        self.echo: IntArray = np.zeros(0, np.int64)
        self.echo_is_self = True  # every echo is the message's own index
        self.set_messages(np.zeros((self.T + self.d, 0)), np.zeros((self.T + self.d, 0)))
        #: per group with a slot in this class, its messages summed per variable
        #: ``(T + d, V_c)`` (``(0, V_c)``: none), or None when stale (see
        #: :func:`gbp_gtsam.solvers.engine.beliefs.update_beliefs`)
        self.part: dict[int, FloatArray | None] = {}
        #: a group's sum was replaced by a fresh one: the beliefs are to be re-summed
        self.dirty = False

    @property
    def T(self) -> int:
        """Packed entries of a ``(d, d)`` precision."""
        return int(self.iu.size)

    @property
    def mean(self) -> FloatArray:
        """Means ``(d, V_c)``, solved first where beliefs changed since the last solve."""
        if self.resolve is not None and np.count_nonzero(self.pending):
            engine = self.resolve[0]()
            if engine is not None:
                engine._solve_means(self.resolve[1])
        return self._mean

    @mean.setter
    def mean(self, value: FloatArray) -> None:
        self._mean = value

    def set_bel(self, bel: FloatArray) -> None:
        """Replace the beliefs by ``bel`` ``(T + d, V_c)``."""
        T = self.T
        self.bel, self.bel_lam, self.bel_eta = bel, bel[:T], bel[T:]

    def set_messages(self, msg: FloatArray, inc: FloatArray) -> None:
        """Replace the messages and incoming messages (each ``(T + d, N_c)``)."""
        T = self.T
        self.msg, self.msg_lam, self.msg_eta = msg, msg[:T], msg[T:]
        self.inc, self.inc_lam, self.inc_eta = inc, inc[:T], inc[T:]

    def unpack(self, lam: FloatArray) -> FloatArray:
        """``(T, n)`` packed → ``(d, d, n)`` full symmetric matrices."""
        out: FloatArray = lam[self.full]
        return out


class GroupState:
    """A factor group plus its potentials and where its messages live.

    Attributes the planner reads: ``g`` (the :class:`FactorGroup`), ``off`` (per slot,
    the first column of the group's messages in its class), ``active`` ``(B,)`` (the
    factor sent a message at its last linearization: not skipped), ``sent`` ``(B,)``
    (its stored messages may be non-zero), ``silent`` ``(B,)`` (updates in a row it has
    been skipped), ``linearized`` ``(B,)`` (it has potentials).
    """

    def __init__(self, group: FactorGroup, cls_of_dim: dict[int, int]) -> None:
        assert group.send is not None and group.echo is not None  # (set by FactorGroup)
        self.g = group
        self.send: BoolArray = group.send
        self.cls = [cls_of_dim[d] for d in group.dims]
        self.off: list[int] = []
        self.D = int(sum(group.dims))
        starts = np.cumsum((0, *group.dims))
        self.slot_idx = [np.arange(starts[s], starts[s + 1]) for s in range(len(group.dims))]
        B = group.size
        self.active: BoolArray = np.ones(B, dtype=bool)
        #: per slot, the cancellation-noise level of its messages (see ``noise.clean``)
        self.noise: list[FloatArray] = [np.zeros(B) for _ in group.dims]
        # binary kinds with a scalar residual: potentials are rank 1, P = v v^T
        kind = group.kind
        self.rank1 = len(group.dims) == 2 and kind is not None and kind.residual_dim == 1
        # rank-1 potentials are kept as v only (v vᵀ is formed where needed)
        self._lam: FloatArray | None = None if self.rank1 else np.zeros((self.D, self.D, B))
        # allocated on first use (a fused rank-1 group under "always" never uses them)
        self._pot_eta: FloatArray | None = None
        self._vec: FloatArray | None = None
        self._lin_mean: FloatArray | None = None
        #: a linear binary group's potentials ``(P, q)`` with the slots swapped, stacked
        #: before the potentials themselves, and the noise levels in the same order
        #: (see :func:`gbp_gtsam.solvers.engine.updates.linear_pair.pair_messages`)
        self.pair_P: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self.linearized: BoolArray = np.zeros(B, dtype=bool)
        #: per slot: is every echo the message's own index (set by the engine)
        self.echo_self: list[bool] = []
        #: per slot ``(targets, echo slot, echo row, echo is own)``, set by the engine
        self.layout: list[SlotLayout] | None = None
        #: per slot, its targets as regular blocks ``(start, n1, n2, stride)`` (variable
        #: ``start + stride i + k`` for row ``i n2 + k``: e.g. chains) or None
        self.blocks: list[Blocks | None] = [None] * len(group.dims)
        #: per slot: does any factor ever send to it
        self.sends = [bool(self.send[:, s].any()) for s in range(len(group.dims))]
        #: message damping of this group (set by the engine from its options)
        self.damping = 0.0
        #: per factor, how many updates in a row it has been silent (skipped) while its
        #: damped message decays (see :func:`decays`)
        self.silent: IntArray = np.zeros(B, dtype=np.int64)
        #: per slot: are its variables distinct (its messages sum by assignment)
        self.unique_slot = [
            bool(B == 0 or np.bincount(group.var[:, s]).max() <= 1) for s in range(len(group.dims))
        ]
        # whether the stored outgoing messages may be non-zero (a skipped factor sends 0)
        self.sent: BoolArray = np.ones(B, dtype=bool)
        # per slot: is its incoming message used (does any *other* slot ever send)?
        self.needs_inc: list[bool] = []
        self.update_needs_inc()

    def update_needs_inc(self) -> None:
        """Per slot: is its incoming message used (does any *other* slot ever send)?"""
        a = len(self.g.dims)
        self.needs_inc = [a == 1 or any(self.sends[:s] + self.sends[s + 1 :]) for s in range(a)]

    @property
    def kind(self) -> FactorKind:
        """The group's factor kind (a kind group: the caller knows it has one)."""
        kind = self.g.kind
        assert kind is not None, f"group {self.g.label} has no factor kind"
        return kind

    @property
    def params(self) -> dict[str, Any]:
        """The group's per-instance parameters ``(B, ...)`` (empty for GTSAM factors)."""
        return self.g.params if self.g.params is not None else {}

    def _zeros(self) -> FloatArray:
        return np.zeros((self.D, self.g.size))

    @property
    def pot_eta(self) -> FloatArray:
        """Potentials' information vectors ``(D, B)``."""
        if self._pot_eta is None:
            self._pot_eta = self._zeros()
        return self._pot_eta

    @pot_eta.setter
    def pot_eta(self, value: FloatArray) -> None:
        self._pot_eta = value

    @property
    def vec(self) -> FloatArray:
        """Rank-1 rows ``(D, B)``: the potentials' precisions are ``v vᵀ``."""
        if self._vec is None:
            self._vec = self._zeros()
        return self._vec

    @property
    def lin_mean(self) -> FloatArray:
        """Linearization points ``(D, B)`` (tangent means at the origins)."""
        if self._lin_mean is None:
            self._lin_mean = self._zeros()
        return self._lin_mean

    @lin_mean.setter
    def lin_mean(self, value: FloatArray) -> None:
        self._lin_mean = value

    @property
    def has_lin_mean(self) -> bool:
        """Whether linearization points were ever recorded."""
        return self._lin_mean is not None

    @property
    def pot_lam(self) -> FloatArray:
        """Potentials' precisions ``(D, D, B)`` (for a rank-1 group, formed from ``vec``)."""
        if self._lam is None:
            out: FloatArray = self.vec[:, None, :] * self.vec[None, :, :]
            return out
        return self._lam

    @property
    def lam(self) -> FloatArray:
        """The stored ``(D, D, B)`` precisions of a group not kept as rank 1."""
        assert self._lam is not None, f"group {self.g.label}: potentials kept as rank 1"
        return self._lam

    def full_potentials(self) -> FloatArray:
        """Stop keeping the potentials as rank 1: the stored ``(D, D, B)`` precisions."""
        if self._lam is None:
            self._lam = self.pot_lam
            self.rank1 = False
        return self._lam


def decays(damping: float) -> int:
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


def mark_sent(gs: GroupState, rows: IntArray, active: BoolArray) -> None:
    """After ``rows`` updated: which still hold a message (active ones, and silenced
    ones whose damped message is still decaying), and their silence counters."""
    gs.silent[rows] = np.where(active, 0, gs.silent[rows] + 1)
    if gs.damping > 0.0:
        decaying = gs.sent[rows] & (gs.silent[rows] < decays(gs.damping))
        gs.sent[rows] = active | decaying
    else:
        gs.sent[rows] = active
