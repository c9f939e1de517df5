"""Multigrid coarse corrections for GBP on a fixed linear model (the outer loop's solves).

GBP is a smoother: it removes the error of the means that varies from a variable to its
neighbours in a few iterations, but an error that is smooth over the graph (a pose graph
slowly bending along a long loop) decays by a factor close to 1 per iteration (measured
on w100's Gauss–Newton system: 0.999). A coarse level removes that part. Variables are
grouped into *aggregates* (a root and the neighbours it claims); an aggregate moves
rigidly, so its coarse variable is one tangent vector at its root:

* a Pose2/Pose3 member follows its root's motion, ``δ_i = Ad(T_i⁻¹ T_r) δ_r``;
* a Point2/Point3 member (2-d/3-d vector joined to a Pose2/Pose3 root) moves with it,
  ``δp = R_r (v + ω × q)`` with ``q = R_rᵀ (p − t_r)``;
* vectors with a vector root of their dimension move with it (``δ_i = δ_r``).

The coarse operator is Galerkin's, ``A_c = Pᵀ A P`` with ``A`` the linear model's
precision (every factor's potential plus the damping, the matrix GBP's fixed point
solves), applied recursively until a handful of coarse variables remain; coarse levels
are smoothed by damped block Jacobi (each coarse variable from its neighbours: local
too), the coarsest (at most ``COARSEST`` variables) is solved exactly. A correction
``Δ = P e`` of the residual equation ``A e = b − A μ`` is handed back to GBP by moving
every message of a multi-variable factor with it, ``η_{f→i} += Λ_{f→i} Δ_i`` (unary
messages are the factors' own potentials and stay): GBP then goes on from means that
include the correction, and its fixed point is unchanged (the exact solution).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl

from gbp_gtsam import lie
from gbp_gtsam.solvers.engine.recentre import shift_packed

if TYPE_CHECKING:
    from gbp_gtsam.solvers.engine import GBPEngine

Array = np.ndarray

#: solve a level exactly when it has at most this many variables
COARSEST = 8
#: the precisions have settled when no belief precision changed by more than this
#: (relative) in an iteration: before, means are too far off for a residual to mean much
#: (a multigrid correction of them diverges, measured on w100)
PRECISION_SETTLED = 1e-3
#: stop coarsening when a level keeps more than this fraction of its variables
STALL = 0.85


@dataclass
class _Level:
    """One level's variables: tangent dimension, space, and value (for ``P``)."""

    dims: Array  # (n,)
    space: Array  # (n,) object: "vector", "Pose2", "Pose3", "other"
    source: Array  # (n,) the fine variable whose value and space it carries
    off: Array = field(init=False)  # (n + 1,) first dof of each variable

    def __post_init__(self) -> None:
        self.off = np.concatenate([[0], np.cumsum(self.dims)]).astype(np.int64)


def _compatible(member: Array, root: Array, mdim: Array, rdim: Array) -> Array:
    """``(k,)`` whether a member of space ``member`` may join a root of space ``root``."""
    same_lie = (member == root) & np.isin(member, ("Pose2", "Pose3", "Rot2", "Rot3"))
    vec = (member == lie.VECTOR) & (root == lie.VECTOR) & (mdim == rdim)
    point = (member == lie.VECTOR) & (
        ((root == "Pose2") & (mdim == 2)) | ((root == "Pose3") & (mdim == 3))
    )
    return np.asarray(same_lie | vec | point)


def _adjacency(pairs: Array, n: int) -> sp.csr_matrix:
    """Symmetric ``(n, n)`` 0/1 adjacency of the variable pairs ``(k, 2)``."""
    keep = pairs[:, 0] != pairs[:, 1]
    i, j = pairs[keep, 0], pairs[keep, 1]
    A = sp.coo_matrix((np.ones(2 * i.size), (np.r_[i, j], np.r_[j, i])), shape=(n, n)).tocsr()
    A.data[:] = 1.0
    return A


def aggregate(
    pairs: Array, level: _Level, rng: np.random.Generator, alone: Array | None = None
) -> tuple[Array, Array]:
    """Aggregates of a level's variables: ``(agg (n,), roots (m,))``.

    Roots are a maximal independent set (Luby's rounds, Lie-group variables first);
    every other variable joins the compatible adjacent root of highest priority, or is
    its own root. Variables ``alone`` ``(n,)`` (bool; e.g. those with a prior, which a
    rigid move of their aggregate would fight) stay singletons. Vectorised: each round
    is a few sparse products.
    """
    n = level.dims.size
    if alone is not None and alone.any():
        keep = ~(alone[pairs[:, 0]] | alone[pairs[:, 1]])
        pairs = pairs[keep]
    adj = _adjacency(pairs, n)
    lie_var = np.isin(level.space, ("Pose2", "Pose3", "Rot2", "Rot3"))
    prio = rng.random(n) + 2.0 * lie_var
    other = level.space == lie.OTHER
    if alone is not None:
        other = other | alone
    state = np.where(other, -1, 0)  # 0 undecided, 1 root, -1 not a root
    while (state == 0).any():
        live = np.where(state == 0, prio, -np.inf)
        best = _neighbour_max(adj, live)
        new = (state == 0) & (prio > best)
        state[new] = 1
        covered = (adj @ new.astype(float)) > 0
        state[(state == 0) & covered] = -1
    roots = np.flatnonzero(state == 1)
    agg = np.full(n, -1, dtype=np.int64)
    agg[roots] = np.arange(roots.size)
    _join(adj, level, roots, prio, agg)
    lone = np.flatnonzero(agg < 0)
    agg[lone] = roots.size + np.arange(lone.size)
    return agg, np.concatenate([roots, lone])


def _neighbour_max(adj: sp.csr_matrix, x: Array) -> Array:
    """``(n,)`` the largest ``x`` among each variable's neighbours (``-inf``: none)."""
    out = np.full(adj.shape[0], -np.inf)
    rows = np.repeat(np.arange(adj.shape[0]), np.diff(adj.indptr))
    np.maximum.at(out, rows, x[adj.indices])
    return out


def _join(adj: sp.csr_matrix, level: _Level, roots: Array, prio: Array, agg: Array) -> None:
    """Each non-root joins its compatible adjacent root of highest priority (in place)."""
    rows = np.repeat(np.arange(adj.shape[0]), np.diff(adj.indptr))
    cols = adj.indices
    is_root = np.zeros(adj.shape[0], dtype=bool)
    is_root[roots] = True
    ok = (agg[rows] < 0) & is_root[cols]
    ok &= _compatible(level.space[rows], level.space[cols], level.dims[rows], level.dims[cols])
    r, c = rows[ok], cols[ok]
    if not r.size:
        return
    order = np.lexsort((-prio[c], r))  # per member, the best root first
    r, c = r[order], c[order]
    first = np.r_[True, r[1:] != r[:-1]]
    agg[r[first]] = agg[c[first]]


@dataclass
class Hierarchy:
    """The aggregates of every level (fixed for a solve) and, after :meth:`update`, the
    prolongations and Galerkin operators at the current linearization.

    ``coarse="exact"``: the first coarse level is factorised and solved exactly (a
    two-grid method; that solve is one centralised step on a system several times smaller
    than the graph). ``coarse="jacobi"``: every coarse level is smoothed by damped block
    Jacobi around the next (a V-cycle, local down to the coarsest level, which is solved
    exactly and has at most :data:`COARSEST` variables).
    """

    levels: list[_Level]
    aggs: list[Array]  # per level but the last: (n_l,) aggregate of each variable
    roots: list[Array]  # per level but the last: (n_{l+1},) root variable (level l index)
    coarse: str = "exact"
    sweeps: int = 2
    P: list[sp.csr_matrix] = field(default_factory=list)
    A: list[sp.csr_matrix] = field(default_factory=list)
    Dinv: list[sp.csr_matrix | None] = field(default_factory=list)
    omega: list[float] = field(default_factory=list)
    b: Array = field(default_factory=lambda: np.zeros(0))
    exact: object | None = None
    #: per fine variable, an orthogonal frame ``F_i`` ``(V, d, d)`` of vector variables:
    #: a member of a vector root then moves as ``δ_i = F_i F_rᵀ δ_r`` (default: ``I``)
    frames: Array | None = None

    @classmethod
    def build(
        cls, engine: GBPEngine, groups: list[int], coarse: str = "exact", seed: int = 0
    ) -> Hierarchy | None:
        """Aggregate the engine's variables through the factors of ``groups`` (one level
        for ``"exact"``, down to :data:`COARSEST` variables for ``"jacobi"``); None when
        nothing coarsens (nothing to gain)."""
        if coarse not in ("exact", "jacobi"):
            raise ValueError(f"coarse={coarse!r}; expected 'exact' or 'jacobi'")
        rng = np.random.default_rng(seed)
        pairs = _variable_pairs(engine, groups)
        n = len(engine.vars.dims)
        fine = _Level(
            np.asarray(engine.vars.dims, dtype=np.int64),
            np.asarray(engine.space, dtype=object),
            np.arange(n),
        )
        levels, aggs, roots = [fine], [], []
        alone: Array | None = _with_priors(engine, groups)
        while levels[-1].dims.size > COARSEST and (coarse == "jacobi" or len(levels) == 1):
            lv = levels[-1]
            agg, root = aggregate(pairs, lv, rng, alone)
            alone = None if alone is None else alone[root]
            if root.size > STALL * lv.dims.size:
                break
            aggs.append(agg)
            roots.append(root)
            levels.append(_Level(lv.dims[root], lv.space[root], lv.source[root]))
            pairs = np.unique(np.sort(agg[pairs], axis=1), axis=0)
        if len(levels) == 1:
            return None
        return cls(levels, aggs, roots, coarse)

    def update(self, engine: GBPEngine, A: sp.csr_matrix, b: Array) -> None:
        """Prolongations at the engine's current values and the Galerkin operators
        ``A_{l+1} = Pᵀ A_l P`` of its linear model ``A``, ``b`` (:func:`assemble`; call
        after every change of the potentials: a linearization, a new damping)."""
        self.b = b
        poses = _values(engine)
        if self.frames is not None:
            poses["frames"] = self.frames
        self.P, self.A, self.Dinv, self.omega = [], [A], [None], [0.0]
        for ell, lv in enumerate(self.levels[:-1]):
            P = _prolongation(lv, self.aggs[ell], self.roots[ell], self.levels[ell + 1], poses)
            self.P.append(P)
            self.A.append((P.T @ self.A[ell] @ P).tocsr())
            if ell + 1 < len(self.levels) - 1:  # a coarse level smoothed by Jacobi
                Dinv, omega = _jacobi(self.A[-1], self.levels[ell + 1])
                self.Dinv.append(Dinv)
                self.omega.append(omega)
        last = self.A[-1]
        reg = sp.identity(last.shape[0]) * 1e-14 * max(float(abs(last.diagonal()).max()), 1.0)
        self.exact = spl.splu((last + reg).tocsc())

    def correction(self, r: Array) -> Array:
        """``Δ`` ``(dofs,)`` ≈ the fine-level error ``A⁻¹ r`` of means whose residual is
        ``r = b − A x``, from the coarse levels: ``P₀ · cycle(P₀ᵀ r)``."""
        return np.asarray(self.P[0] @ self._cycle(1, self.P[0].T @ r))

    def _cycle(self, ell: int, r: Array) -> Array:
        """Approximate ``A_ell⁻¹ r``: Jacobi sweeps around the next coarser correction;
        the last level exactly."""
        if ell == len(self.A) - 1:
            assert self.exact is not None
            return np.asarray(self.exact.solve(r))  # type: ignore[attr-defined]
        A, Dinv, w = self.A[ell], self.Dinv[ell], self.omega[ell]
        assert Dinv is not None
        e = w * (Dinv @ r)
        for _ in range(self.sweeps - 1):
            e += w * (Dinv @ (r - A @ e))
        e += self.P[ell] @ self._cycle(ell + 1, self.P[ell].T @ (r - A @ e))
        for _ in range(self.sweeps):
            e += w * (Dinv @ (r - A @ e))
        return np.asarray(e)


def _with_priors(engine: GBPEngine, groups: list[int]) -> Array:
    """``(V,)`` the variables a unary factor of ``groups`` touches."""
    out = np.zeros(len(engine.vars.dims), dtype=bool)
    for gi in groups:
        g = engine.groups[gi].g
        if len(g.dims) == 1:
            out[g.var[:, 0]] = True
    return out


def _variable_pairs(engine: GBPEngine, groups: list[int]) -> Array:
    """``(k, 2)`` the pairs of variables that share a factor of ``groups``."""
    out = []
    for gi in groups:
        var = engine.groups[gi].g.var
        a = var.shape[1]
        for s in range(a):
            for t in range(s + 1, a):
                out.append(var[:, [s, t]])
    if not out:
        return np.zeros((0, 2), dtype=np.int64)
    return np.unique(np.sort(np.concatenate(out), axis=1), axis=0)


def _dofs(engine: GBPEngine) -> tuple[Array, list[Array]]:
    """Fine dof offsets ``(V + 1,)`` and per class the ``(d, V_c)`` dof of each mean."""
    dims = np.asarray(engine.vars.dims, dtype=np.int64)
    off = np.concatenate([[0], np.cumsum(dims)])
    return off, [off[cl.var][None, :] + np.arange(cl.d)[:, None] for cl in engine.classes]


def assemble(engine: GBPEngine) -> tuple[sp.csr_matrix, Array]:
    """The linear model GBP solves: ``A`` ``(N, N)`` (every active factor's potential
    precision summed) and ``b`` ``(N,)`` (their information vectors), fine dofs in
    variable order."""
    off, _ = _dofs(engine)
    rows, cols, vals = [], [], []
    b = np.zeros(int(off[-1]))
    for gs in engine.groups:
        if gs.g.size == 0:
            continue
        idx = np.concatenate(
            [off[gs.g.var[:, s]][None, :] + np.arange(d)[:, None] for s, d in enumerate(gs.g.dims)]
        )  # (D, B)
        act = gs.active & gs.linearized
        P = gs.pot_lam[:, :, act]
        q = gs.pot_eta[:, act]
        ia = idx[:, act]
        rows.append(np.broadcast_to(ia[:, None, :], P.shape).ravel())
        cols.append(np.broadcast_to(ia[None, :, :], P.shape).ravel())
        vals.append(P.ravel())
        b += np.bincount(ia.ravel(), weights=q.ravel(), minlength=b.size)
    N = int(off[-1])
    A = sp.coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(N, N)
    ).tocsr()
    return A, b


def means_vector(engine: GBPEngine, means: list[Array] | None = None) -> Array:
    """The engine's means (or per class ``(d, V_c)`` arrays ``means``) as one ``(N,)``
    vector in fine dof order."""
    off, dofs = _dofs(engine)
    x = np.zeros(int(off[-1]))
    for c, (cl, ix) in enumerate(zip(engine.classes, dofs, strict=True)):
        x[ix] = cl.mean if means is None else means[c]
    return x


def inject(engine: GBPEngine, delta: Array, groups: list[int]) -> None:
    """Move every message of a multi-variable factor of ``groups`` by ``Δ`` at its target,
    ``η += Λ Δ``, then re-sum the beliefs (the means then include ``Δ``, to the extent
    those messages carry the beliefs)."""
    _, dofs = _dofs(engine)
    moved = np.zeros(len(engine.groups), dtype=bool)
    moved[[gi for gi in groups if len(engine.groups[gi].g.dims) > 1]] = True
    for c, (cl, ix) in enumerate(zip(engine.classes, dofs, strict=True)):
        mask = np.zeros(cl.target.size, dtype=bool)
        for gi, gs in enumerate(engine.groups):
            if not moved[gi]:
                continue
            for s, cs in enumerate(gs.cls):
                if cs == c:
                    mask[gs.off[s] : gs.off[s] + gs.g.size] = True
        if not mask.any():
            continue
        cols = np.flatnonzero(mask)
        dm = delta[ix][:, cl.target[cols]]
        sub = np.take(cl.msg, cols, axis=1)
        shift_packed(sub, -dm, cl.full)
        cl.msg[cl.T :, cols] = sub[cl.T :]
    engine.refresh_beliefs()


def _values(engine: GBPEngine) -> dict[str, Array]:
    """Per Lie space, ``(V, *shape)`` the current value of every variable (rows of
    other variables zero); ``"vector"``: ``(V, 3)`` vector means padded (points)."""
    V = len(engine.vars.dims)
    out: dict[str, Array] = {}
    for name, (ids, _) in engine.lie.items():
        G = lie.GROUPS[name]
        rows = np.zeros((V, *G.shape))
        rows[ids] = engine._lie_values(name, ids)
        out[name] = rows
    vec = np.zeros((V, 3))
    for cl in engine.classes:
        if cl.d <= 3:
            vec[cl.var, : cl.d] = cl.mean.T
    out[lie.VECTOR] = vec
    return out


def _prolongation(
    lv: _Level, agg: Array, roots: Array, coarse: _Level, values: dict[str, Array]
) -> sp.csr_matrix:
    """``P`` ``(dofs_l, dofs_{l+1})``: each variable's tangent as its aggregate's rigid
    motion (see the module docstring)."""
    n = lv.dims.size
    root_of = roots[agg]  # (n,) level-l index of each variable's root
    src, rsrc = lv.source, lv.source[root_of]
    rows, cols, vals = [], [], []
    for (ms, rs, d), i in _by_spaces(lv.space, lv.space[root_of], lv.dims).items():
        dr = int(lv.dims[root_of[i[0]]])
        blocks = _blocks(ms, rs, d, dr, src[i], rsrc[i], values)  # (k, d, dr)
        r = lv.off[i][:, None, None] + np.arange(d)[None, :, None]
        c = coarse.off[agg[i]][:, None, None] + np.arange(dr)[None, None, :]
        rows.append(np.broadcast_to(r, blocks.shape).ravel())
        cols.append(np.broadcast_to(c, blocks.shape).ravel())
        vals.append(blocks.ravel())
    shape = (int(lv.off[n]), int(coarse.off[-1]))
    return sp.coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=shape
    ).tocsr()


def _by_spaces(space: Array, rspace: Array, dims: Array) -> dict[tuple[str, str, int], Array]:
    """Variable indices grouped by (their space, their root's space, their dimension)."""
    keys = np.array([f"{a}|{b}|{d}" for a, b, d in zip(space, rspace, dims, strict=True)])
    out = {}
    for k in np.unique(keys):
        a, b, d = k.split("|")
        out[(a, b, int(d))] = np.flatnonzero(keys == k)
    return out


def _blocks(
    ms: str, rs: str, d: int, dr: int, src: Array, rsrc: Array, values: dict[str, Array]
) -> Array:
    """``(k, d, dr)`` prolongation blocks of members (fine sources ``src``) of roots
    (``rsrc``), spaces ``ms`` and ``rs``."""
    k = src.size
    if ms == rs and ms in lie.GROUPS:
        G = lie.GROUPS[ms]
        X = values[ms]
        return np.asarray(G.adjoint(G.between(X[src], X[rsrc])))
    if ms == lie.VECTOR and rs == lie.VECTOR:
        F = values.get("frames")
        if F is not None and d == dr:
            return np.asarray(np.einsum("kij,klj->kil", F[src], F[rsrc]))
        return np.broadcast_to(np.eye(d), (k, d, d)).copy()
    if ms == lie.VECTOR and rs == "Pose2":
        T = values["Pose2"][rsrc]
        c, s = np.cos(T[:, 2]), np.sin(T[:, 2])
        p = values[lie.VECTOR][src, :2] - T[:, :2]
        q = np.stack([c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]], axis=1)
        Rr = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
        local = np.zeros((k, 2, 3))
        local[:, 0, 0] = local[:, 1, 1] = 1.0
        local[:, 0, 2], local[:, 1, 2] = -q[:, 1], q[:, 0]
        block: Array = np.einsum("kij,kjl->kil", Rr, local)
        return block
    if ms == lie.VECTOR and rs == "Pose3":
        T = values["Pose3"][rsrc]
        Rr, t = T[:, :3, :3], T[:, :3, 3]
        q = np.einsum("kji,kj->ki", Rr, values[lie.VECTOR][src] - t)
        local = np.zeros((k, 3, 6))
        local[:, :, 3:] = np.eye(3)
        local[:, 0, 1], local[:, 0, 2] = q[:, 2], -q[:, 1]
        local[:, 1, 0], local[:, 1, 2] = -q[:, 2], q[:, 0]
        local[:, 2, 0], local[:, 2, 1] = q[:, 1], -q[:, 0]
        block3: Array = np.einsum("kij,kjl->kil", Rr, local)
        return block3
    if ms == rs and d == dr:  # a singleton of another space: itself
        return np.broadcast_to(np.eye(d), (k, d, d)).copy()
    raise ValueError(f"no prolongation of a {ms} member of a {rs} root")


def _jacobi(A: sp.csr_matrix, lv: _Level) -> tuple[sp.csr_matrix, float]:
    """Block-Jacobi smoother of ``A`` (one diagonal block per variable of ``lv``): the
    blocks' inverses as a sparse matrix and a safe damping ``ω = 1 / (1.1 ρ(D⁻¹A))``
    (power iterations)."""
    rows, cols, vals = [], [], []
    for d in np.unique(lv.dims).tolist():
        ids = np.flatnonzero(lv.dims == d)
        shape = (ids.size, d, d)
        r = np.broadcast_to(lv.off[ids][:, None, None] + np.arange(d)[None, :, None], shape)
        c = np.broadcast_to(lv.off[ids][:, None, None] + np.arange(d)[None, None, :], shape)
        blocks = np.asarray(A[r.ravel(), c.ravel()]).reshape(shape)
        scale = np.abs(blocks).max(axis=(1, 2), keepdims=True)
        inv = np.linalg.inv(blocks + 1e-12 * np.where(scale > 0, scale, 1.0) * np.eye(d))
        rows.append(r.ravel())
        cols.append(c.ravel())
        vals.append(inv.ravel())
    N = A.shape[0]
    Dinv = sp.coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(N, N)
    ).tocsr()
    v = np.random.default_rng(0).standard_normal(N)
    rho = 1.0
    for _ in range(10):
        w = Dinv @ (A @ v)
        rho = float(np.linalg.norm(w) / max(float(np.linalg.norm(v)), 1e-300))
        v = w / max(float(np.linalg.norm(w)), 1e-300)
    return Dinv, 1.0 / max(1.1 * rho, 1e-12)
