"""The centralised reference of a timestep: every robot's horizon graph in one GTSAM
``NonlinearFactorGraph`` (one factor per pair of linked robots per horizon step for each
``pairs`` term), solved by Levenberg–Marquardt. ``solver = "lm"`` plans with it;
``record_gap`` measures GBP against it. The graph is built from the same
:class:`~gbp_gtsam.scenarios.planning.horizon.HorizonModel` as the batched planner's, so a
user's factor is in the reference too.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypeAlias

import gtsam
import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from gbp_gtsam.factors import FactorKind
from gbp_gtsam.scenarios.planning.config import PlannerConfig
from gbp_gtsam.scenarios.planning.horizon import HorizonModel, HorizonTerm, variables
from gbp_gtsam.scenarios.planning.robots import Robot

#: Means ``(N, K, 4)`` and gaps ``(K-1,)`` (m, m/s, s).
Array: TypeAlias = npt.NDArray[np.float64]


def variable_key(rid: int, k: int, K: int) -> int:
    """GTSAM key of horizon variable ``k`` of robot ``rid`` (``rid * K + k``)."""
    return int(rid * K + k)


def joint_graph(
    robots: Sequence[Robot],
    config: PlannerConfig,
    model: HorizonModel,
    dts: Array,
    means: Array | None = None,
) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """The joint graph of ``robots`` and its initial values.

    Pairs are those within ``r_comms`` now; ``means`` ``(N, K, 4)`` (default: the robots'
    current estimates) are the initial values; ``dts`` ``(K-1,)`` s the dynamics factors'
    gaps. A term's factors use its reference kind (the tracking factor: the robots'
    current segments and the exact Jacobian).
    """
    K = dts.size + 1
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    own = [_OwnTerm(t, robots, K) for t in model.own] if robots else []
    for i, r in enumerate(robots):
        mu = r.mean if means is None else means[i]
        key = [variable_key(r.rid, k, K) for k in range(K)]
        for k in range(K):
            values.insert(key[k], np.asarray(mu[k], dtype=float))
        graph.add(model.anchor.custom_factor([key[0]], target=r.state))
        graph.add(model.anchor.custom_factor([key[K - 1]], target=r.horizon))
        for k in range(K - 1):
            graph.add(model.dynamics.custom_factor([key[k], key[k + 1]], dt=np.float64(dts[k])))
        for term in own:
            term.add(graph, i, key)
    if len(robots) > 1:
        pos = np.stack([r.state[:2] for r in robots])
        pairs = list(cKDTree(pos).query_pairs(config.planning.r_comms))
        for pair_term in model.pairs:
            _add_pairs(graph, pair_term, pair_term.reference(robots), robots, pairs, K)
    return graph, values


class _OwnTerm:
    """One of a robot's own terms in the joint graph: its reference kind and every robot's
    instance params (robot-major, as the planner's)."""

    def __init__(self, term: HorizonTerm, robots: Sequence[Robot], K: int) -> None:
        self.term, self.kind = term, term.reference(robots)
        self.ks = variables(term.on, K)
        self.params = term.instance_params(robots, self.ks) if self.ks.size else {}

    def add(self, graph: gtsam.NonlinearFactorGraph, i: int, key: list[int]) -> None:
        """Robot ``i``'s instances, on its variables' ``key``."""
        at = i * self.ks.size  # robot-major: robot i's instances
        for n, k in enumerate(self.ks):
            one = {name: v[at + n] for name, v in self.params.items()}
            keys = [key[k]] if self.term.unary else [key[k], key[k + 1]]
            graph.add(self.kind.custom_factor(keys, **one))


def _add_pairs(
    graph: gtsam.NonlinearFactorGraph,
    term: HorizonTerm,
    kind: FactorKind,
    robots: Sequence[Robot],
    pairs: list[tuple[int, int]],
    K: int,
) -> None:
    """One instance of a pairs term per linked pair and step ``k = 1..K-1``."""
    if not pairs:
        return
    a, b = (np.array(x, dtype=np.int64) for x in zip(*pairs, strict=True))
    radii = np.array([r.radius for r in robots])
    params = term.pair_params(radii[a], radii[b])
    for p, (i, j) in enumerate(pairs):
        one = {name: v[p] for name, v in params.items()}
        for k in range(1, K):
            keys = [variable_key(robots[i].rid, k, K), variable_key(robots[j].rid, k, K)]
            graph.add(kind.custom_factor(keys, **one))


def means_from_values(values: gtsam.Values, robots: Sequence[Robot], K: int) -> Array:
    """The robots' horizon means ``(N, K, 4)`` read from ``values``."""
    return np.stack(
        [np.stack([values.atVector(variable_key(r.rid, k, K)) for k in range(K)]) for r in robots]
    )


def solve_joint(graph: gtsam.NonlinearFactorGraph, initial: gtsam.Values) -> gtsam.Values:
    """The centralised optimum of a joint graph by :func:`~gbp_gtsam.solvers.solve_lm`.

    Factor kinds are linearised in batches; no marginals; the information check is off
    (velocities of a stopped robot may be unconstrained by anything but its anchors).
    """
    from gbp_gtsam.solvers.lm import LMConfig, solve_lm

    config = LMConfig(
        max_iterations=200, marginals=False, check_information=False, check_jacobians=False
    )
    return solve_lm(graph, initial, config).values
