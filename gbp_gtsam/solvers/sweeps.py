"""Factor schedules that see the engine: tree sweeps and residual priority.

A schedule decides which factors update their outgoing messages at each iteration
(``GBPConfig.schedule``). Any schedule under which every factor keeps updating has
the same fixed points as synchronous flooding: a fixed point is a set of messages
each of which equals its own update, whatever the order in which they were computed.
The schedules here guarantee more, a **bound**: every factor updates at least once in
every :attr:`FactorSchedule.period` consecutive iterations (from iteration 1; random
dropout, if enabled, can skip an update). One such window is "a full round".

* :class:`TreeSweep`: a breadth-first spanning tree of the binary factors, rooted at
  the anchored variable. Each cycle of ``2 L + 1`` iterations (``L`` the tree's depth)
  starts with the off-tree factors (loop closures, factors of 3+ variables), then sends
  the root's information down the tree level by level (iterations ``2 … L+1``) and
  collects it back up (``L+2 … 2L+1``); unary factors update at every iteration. On a
  tree, the down pass alone gives the exact means of a linear graph, as ``L``
  flooding iterations do, but each iteration updates one level only: the engine's
  cost of an iteration is then proportional to that level (``GBPEngine.recentre``
  and the sparse belief sums).
* :class:`ResidualPriority`: each iteration, the ``fraction`` of factors whose
  variables' beliefs changed most since the factor last updated (belief change
  measured per variable as the mean step in standard deviations plus the relative
  change of the precision), plus every factor that has not updated for
  ``max_age - 1`` iterations. ``period = max_age``.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

if TYPE_CHECKING:
    from gbp_gtsam.solvers.engine import GBPEngine

Array = np.ndarray


class FactorSchedule:
    """A schedule with the engine in view (subclasses implement :meth:`masks`).

    Attributes:
        period: every factor updates at least once in every ``period`` consecutive
            iterations (set once the schedule has seen the engine).
    """

    period: int = 1

    def masks(self, engine: GBPEngine, t: int) -> dict[int, Array]:
        """Per group index of ``engine``, the ``(B,)`` bool mask of the factors that
        update at iteration ``t`` (1-based)."""
        raise NotImplementedError

    def _bind(self, engine: GBPEngine) -> bool:
        """True when ``engine`` is new to this schedule (state must be rebuilt)."""
        ref = getattr(self, "_engine", None)
        if ref is not None and ref() is engine:
            return False
        self._engine = weakref.ref(engine)
        return True


def _binary_edges(engine: GBPEngine) -> tuple[Array, Array, Array, Array]:
    """All binary factors as ``(u, v, group, row)`` arrays of global variable ids."""
    us, vs, gis, rows = [], [], [], []
    for gi, gs in enumerate(engine.groups):
        var = gs.g.var
        if var.shape[1] != 2 or var.shape[0] == 0:
            continue
        us.append(var[:, 0])
        vs.append(var[:, 1])
        gis.append(np.full(var.shape[0], gi))
        rows.append(np.arange(var.shape[0]))
    if not us:
        e = np.zeros(0, dtype=np.int64)
        return e, e, e, e
    u, v, g, r = (np.concatenate(x).astype(np.int64) for x in (us, vs, gis, rows))
    return u, v, g, r


def _bfs(A: Any, r: int) -> tuple[Array, Array, Array]:
    """Breadth-first ``(order, predecessors, depth)`` from ``r`` (depth -1 off its component)."""
    order, pred = breadth_first_order(A, r, directed=False, return_predecessors=True)
    depth = np.full(A.shape[0], -1, dtype=np.int64)
    depth[r] = 0
    for x in order[1:]:  # in BFS order a parent's depth is known first
        depth[x] = depth[pred[x]] + 1
    return order, pred, depth


def _root_of(A: Any, members: Array, anchored: Array) -> int:
    """A root of small depth: the anchored variable (one with a unary factor) nearest to
    the component's approximate centre (midpoint of a double-sweep BFS diameter)."""
    _, _, d0 = _bfs(A, int(members[0]))
    a = int(members[np.argmax(d0[members])])
    _, pred, da = _bfs(A, a)
    b = int(members[np.argmax(da[members])])
    path = [b]
    while path[-1] != a:
        path.append(int(pred[path[-1]]))
    centre = path[len(path) // 2]
    cand = members[anchored[members]]
    if cand.size == 0:
        return centre
    _, _, dc = _bfs(A, centre)
    return int(cand[np.argmin(dc[cand])])


@dataclass
class TreeSweep(FactorSchedule):
    """Down-and-up sweeps of a breadth-first spanning tree (see the module docstring).

    Args:
        root: GTSAM key of the root (default: per connected component, the variable with
            a unary factor nearest to the component's centre, or the centre itself).
    """

    root: int | None = None
    levels: int = field(default=0, init=False)

    def _build(self, engine: GBPEngine) -> None:
        V = len(engine.vars.dims)
        u, v, gi, row = _binary_edges(engine)
        A = coo_matrix((np.ones(u.size), (u, v)), shape=(V, V)).tocsr()
        A = A + A.T
        ncomp, comp = connected_components(A, directed=False)
        anchored = np.zeros(V, dtype=bool)
        for gs in engine.groups:
            if gs.g.var.shape[1] == 1:
                anchored[gs.g.var[:, 0]] = True
        depth = np.zeros(V, dtype=np.int64)
        pred = np.full(V, -1, dtype=np.int64)
        want = None if self.root is None else engine.vars.index.get(int(self.root))
        for c in range(ncomp):
            members = np.flatnonzero(comp == c)
            if want is not None and comp[want] == c:
                r = int(want)
            else:
                r = _root_of(A, members, anchored)
            order, p, dep = _bfs(A, r)
            depth[order] = dep[order]
            pred[order[1:]] = p[order[1:]]
        self.levels = int(depth.max()) if V else 0
        # the tree edge of each non-root variable: the first factor joining it to its parent
        child = np.flatnonzero(pred >= 0)
        lo, hi = np.minimum(u, v), np.maximum(u, v)
        key = lo * V + hi
        ukey, first = np.unique(key, return_index=True)
        tkey = np.minimum(child, pred[child]) * V + np.maximum(child, pred[child])
        edge = first[np.searchsorted(ukey, tkey)]
        level_of_edge = np.zeros(u.size, dtype=np.int64)  # 0: off the tree
        level_of_edge[edge] = depth[child]
        self._level: dict[int, Array] = {}
        self._off: dict[int, Array] = {}
        self._unary: list[int] = []
        self._sizes = {g: gs.g.size for g, gs in enumerate(engine.groups)}
        for g, gs in enumerate(engine.groups):
            a = gs.g.var.shape[1]
            if a == 1:
                self._unary.append(g)
                continue
            lev = np.zeros(gs.g.size, dtype=np.int64)  # non-binary factors: off the tree
            if a == 2:
                mine = gi == g
                lev[row[mine]] = level_of_edge[mine]
            self._level[g] = lev
        self.period = 2 * self.levels + 1

    def masks(self, engine: GBPEngine, t: int) -> dict[int, Array]:
        if self._bind(engine):
            self._build(engine)
        L = self.levels
        k = (t - 1) % self.period
        # level 0 (off-tree factors), down 1 … L, then up L … 1
        level = k if k <= L else 2 * L + 1 - k
        out = {g: np.ones(self._sizes[g], dtype=bool) for g in self._unary}
        for g, lev in self._level.items():
            out[g] = lev == level
        return out


@dataclass
class ResidualPriority(FactorSchedule):
    """Update the factors whose variables changed most (see the module docstring).

    Args:
        fraction: share of all factors chosen by priority each iteration, in (0, 1].
        max_age: every factor updates at least once every ``max_age`` iterations (>= 1).
    """

    fraction: float = 0.25
    max_age: int = 8

    def __post_init__(self) -> None:
        if not 0.0 < self.fraction <= 1.0:
            raise ValueError(f"fraction={self.fraction}; expected 0 < fraction <= 1")
        if self.max_age < 1:
            raise ValueError(f"max_age={self.max_age}; expected >= 1")
        self.period = self.max_age

    def _build(self, engine: GBPEngine) -> None:
        self._acc = np.zeros(len(engine.vars.dims))
        self._prev: dict[int, tuple[Array, Array]] | None = None
        self._snap = {g: np.full(gs.g.var.shape, -np.inf) for g, gs in enumerate(engine.groups)}
        self._last = {g: np.zeros(gs.g.size, dtype=np.int64) for g, gs in enumerate(engine.groups)}

    def _changes(self, engine: GBPEngine) -> Array:
        """Per variable: mean step (in standard deviations) + relative precision change
        since the previous call."""
        out = np.zeros(len(engine.vars.dims))
        prev = self._prev or {}
        now: dict[int, tuple[Array, Array]] = {}
        vector = np.asarray(engine.vars.vector, dtype=bool)
        for c, cl in enumerate(engine.classes):
            if cl.var.size == 0:
                continue
            mean = cl.mean.copy()
            lam = cl.bel_lam.copy()
            now[c] = (mean, lam)
            assert cl.full is not None  # set when the class is built
            diag = lam[cl.full[np.arange(cl.d), np.arange(cl.d)]]
            sd = np.sqrt(np.maximum(diag.max(axis=0), 0.0))
            if c in prev:
                pm, pl = prev[c]
                vec = vector[cl.var]
                # manifold means are their step since the last re-centring
                step = np.where(vec[None, :], mean - pm, mean)
                rel = np.abs(lam - pl).max(axis=0) / np.maximum(np.abs(lam).max(axis=0), 1e-300)
            else:
                step = np.zeros_like(mean)
                rel = np.ones(cl.var.size)
            out[cl.var] = np.abs(step).max(axis=0) * sd + rel
        self._prev = now
        return out

    def masks(self, engine: GBPEngine, t: int) -> dict[int, Array]:
        if self._bind(engine):
            self._build(engine)
        self._acc += self._changes(engine)
        acc = self._acc
        prio: dict[int, Array] = {}
        for g, gs in enumerate(engine.groups):
            if gs.g.size == 0:
                continue
            prio[g] = (acc[gs.g.var] - self._snap[g]).max(axis=1)  # never updated: +inf
        allp = np.concatenate(list(prio.values())) if prio else np.zeros(0)
        k = max(1, int(np.ceil(self.fraction * allp.size)))
        thr = np.partition(allp, allp.size - k)[allp.size - k] if allp.size else np.inf
        out = {}
        for g, p in prio.items():
            m = ((p >= thr) & (p > 0.0)) | (t - self._last[g] >= self.max_age)
            m |= ~np.isfinite(p)
            out[g] = m
            gs = engine.groups[g]
            self._snap[g][m] = acc[gs.g.var[m]]
            self._last[g][m] = t
        return out
