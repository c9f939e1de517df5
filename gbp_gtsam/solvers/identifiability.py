"""Before iterating: variables that no factor can ever inform are named, not iterated on.

GBP on a graph that leaves some direction of a variable free (no factor constrains it, or
a gauge freedom: a component of only relative factors, with no prior) cannot converge to
anything: the beliefs stay singular and the means wherever they started. Two tests, per
connected component of the graph, run before the first iteration:

1. **Counting** (structural, exact): the information of a component has rank at most
   ``Σ_f min(m_f, D_f)`` (residual length ``m_f``, stacked dimension ``D_f`` of factor
   ``f``); when that is less than ``Σ_v d_v`` (the component's tangent dimensions) some
   direction is free whatever the values.
2. **Elimination** (numerical): the graph linearised at the initial values is eliminated
   component by component (GTSAM's sparse elimination, the test behind its
   ``IndeterminantLinearSystemException``). A component that is singular *and* whose
   factors all keep their rank everywhere (linear kinds, GTSAM factors without a robust
   loss: their information at one point is their information at every point) can never
   be determined. A component containing a factor whose rank can change with the state
   (a kind with a ``skip`` predicate or ``rank_varies``, or a robust loss: e.g. an
   inter-robot factor out of range) may still gain information while GBP runs: it is
   not refused here, and GBP reports it at the end if it stays singular. For components
   of up to :data:`DENSE_LIMIT` tangent dimensions a singular verdict is confirmed by an
   eigen-decomposition of the scaled information (so a merely ill-conditioned component
   is not refused), and the variables spanning the free directions are named.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import gtsam
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from gbp_gtsam.factors.kind import FactorKind
from gbp_gtsam.solvers.graph import FactorGroup, Variables, key_name

Array = np.ndarray

#: Components up to this many tangent dimensions get a dense rank confirmation.
DENSE_LIMIT = 2000

#: A direction whose scaled information is below this fraction of the largest is free.
NULL_TOL = 1e-10


class UnidentifiableError(ValueError):
    """Some variables can never receive information; ``keys`` names them."""

    def __init__(self, message: str, keys: Sequence[int]) -> None:
        super().__init__(message)
        self.keys = tuple(int(k) for k in keys)


def rank_may_vary(kind: FactorKind | None, factor: object | None = None) -> bool:
    """Whether a factor's information rank can change with the state (see module doc)."""
    if kind is not None:
        overrides_skip = type(kind).skip is not FactorKind.skip
        varies = getattr(kind, "rank_varies", False)
        return bool(overrides_skip or kind.robust is not None or varies)
    if isinstance(factor, gtsam.NoiseModelFactor):
        return isinstance(factor.noiseModel(), gtsam.noiseModel.Robust)
    return False


def components(variables: Variables, groups: Sequence[FactorGroup]) -> tuple[int, Array]:
    """Connected components of the variables through the factors: ``(count, labels (V,))``."""
    V = len(variables.keys)
    rows, cols = [np.arange(V)], [np.arange(V)]
    for g in groups:
        for s in range(1, g.var.shape[1]):
            rows.append(g.var[:, 0])
            cols.append(g.var[:, s])
    r, c = np.concatenate(rows), np.concatenate(cols)
    adj = coo_matrix((np.ones(r.size), (r, c)), shape=(V, V))
    count: int
    labels: Array
    count, labels = connected_components(adj, directed=False)
    return count, labels


def _names(keys: Sequence[int], limit: int = 10) -> str:
    shown = ", ".join(key_name(k) for k in keys[:limit])
    return shown + (f" and {len(keys) - limit} more" if len(keys) > limit else "")


def check_identifiable(
    graph: gtsam.NonlinearFactorGraph,
    initial: gtsam.Values,
    variables: Variables,
    groups: Sequence[FactorGroup],
) -> None:
    """Raise :class:`UnidentifiableError` naming variables no factor can ever inform.

    See the module docstring for the two tests. ``variables`` and ``groups`` come from
    :func:`~gbp_gtsam.solvers.graph.analyse` of ``graph`` and ``initial``.
    """
    n_comp, label = components(variables, groups)
    dims = np.asarray(variables.dims, dtype=np.int64)
    need = np.bincount(label, weights=dims, minlength=n_comp)
    have = np.zeros(n_comp)
    varies = np.zeros(n_comp, dtype=bool)
    members: list[list[int]] = [[] for _ in range(n_comp)]
    for g in groups:
        D = int(sum(g.dims))
        comp = label[g.var[:, 0]]
        if g.kind is not None:
            m = np.full(g.size, g.kind.residual_dim)
            varies[comp] |= rank_may_vary(g.kind)
        else:
            assert g.factors is not None  # a group without a kind holds its GTSAM factors
            m = np.array([f.dim() for f in g.factors])
            varies[comp] |= np.array([rank_may_vary(None, f) for f in g.factors], dtype=np.bool_)
        np.add.at(have, comp, np.minimum(m, D))
        assert g.source is not None  # filled by FactorGroup.__post_init__
        for c, src in zip(comp.tolist(), g.source.tolist(), strict=True):
            members[c].append(int(src))
    short = np.flatnonzero(have < need)
    if short.size:
        c = int(short[0])
        keys = variables.keys[label == c].tolist()
        raise UnidentifiableError(
            f"variables with no information in some direction: {_names(keys)} (a component "
            f"of {len(keys)} variable(s), {int(need[c])} tangent dimensions, whose factors "
            f"carry at most {int(have[c])} independent constraints: add a prior or "
            "another factor on them)",
            keys,
        )
    _check_elimination(graph, initial, variables, label, n_comp, members, varies)


def _check_elimination(
    graph: gtsam.NonlinearFactorGraph,
    initial: gtsam.Values,
    variables: Variables,
    label: Array,
    n_comp: int,
    members: list[list[int]],
    varies: Array,
) -> None:
    lin = graph.linearize(initial)
    keys = variables.keys
    for c in range(n_comp):
        if varies[c]:
            continue
        sub = gtsam.GaussianFactorGraph()
        for i in members[c]:
            f = lin.at(i)
            if f is not None:
                sub.push_back(f)
        try:
            sub.eliminateMultifrontal()
            continue
        except RuntimeError as exc:
            if "Indeterminate" not in str(exc) and "Indeterminant" not in str(exc):
                raise
            near = re.search(r"near variable\s+(\d+)", str(exc))
        comp_keys = keys[label == c].tolist()
        free = comp_keys
        dim = int(np.asarray(variables.dims)[label == c].sum())
        if dim <= DENSE_LIMIT:
            free = _free_keys(sub, comp_keys, variables)
            if not free:
                continue  # ill-conditioned for GTSAM's elimination, not singular
        where = f" (GTSAM stopped near {key_name(int(near.group(1)))})" if near else ""
        raise UnidentifiableError(
            f"variables with no information in some direction: {_names(free)}: their "
            f"component of {len(comp_keys)} variable(s) is singular at the initial values "
            f"and no factor in it can gain rank{where}. Typical causes: only relative "
            "factors and no prior (a gauge freedom), or a variable that only appears in "
            "factors that do not constrain all of its directions",
            free,
        )


def _free_keys(sub: gtsam.GaussianFactorGraph, keys: list[int], variables: Variables) -> list[int]:
    """Keys spanning the null space of ``sub``'s information (scaled to unit diagonal)."""
    order = gtsam.Ordering()
    for k in keys:
        order.push_back(int(k))
    lam, _ = sub.hessian(order)
    if not np.all(np.isfinite(lam)):
        return []  # a broken linearisation is GBP's to report (it diverges), not a gauge
    d = np.sqrt(np.maximum(np.diag(lam), 0.0))
    scale = np.where(d > 0, 1.0 / np.where(d > 0, d, 1.0), 0.0)
    scaled = lam * scale[:, None] * scale[None, :]
    w, vecs = np.linalg.eigh(scaled)
    top = max(float(w.max()), 1e-300)
    null = w <= NULL_TOL * top
    if not null.any():
        return []
    weight = np.abs(vecs[:, null]).max(axis=1) > 1e-6
    dims = [int(variables.dims[variables.index[int(k)]]) for k in keys]
    starts = np.cumsum([0, *dims])
    return [k for j, k in enumerate(keys) if weight[starts[j] : starts[j + 1]].any()]
