"""The centralised reference of a timestep: every robot's horizon graph in one GTSAM
``NonlinearFactorGraph`` (one inter-robot factor per pair per horizon step), solved by
Levenberg–Marquardt. ``solver = "lm"`` plans with it; ``record_gap`` measures GBP against it.
"""

from __future__ import annotations

from collections.abc import Sequence

import gtsam
import numpy as np
from scipy.spatial import cKDTree

from gbp_gtsam.factors import TrackingFactor
from gbp_gtsam.scenarios.planning.config import PlannerConfig
from gbp_gtsam.scenarios.planning.kinds import PlanningKinds
from gbp_gtsam.scenarios.planning.robots import Robot

Array = np.ndarray


def variable_key(rid: int, k: int, K: int) -> int:
    """GTSAM key of horizon variable ``k`` of robot ``rid`` (``rid * K + k``)."""
    return int(rid * K + k)


def joint_graph(
    robots: Sequence[Robot],
    config: PlannerConfig,
    kinds: PlanningKinds,
    dts: Array,
    means: Array | None = None,
) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """The joint graph of ``robots`` and its initial values.

    Pairs are those within ``r_comms`` now; ``means`` ``(N, K, 4)`` (default: the robots'
    current estimates) are the initial values; ``dts`` ``(K-1,)`` s the dynamics factors'
    gaps. In mode ``pt`` the tracking factors use the robots' current segments and the
    exact Jacobian.
    """
    K = dts.size + 1
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    tracking = None
    if config.run.mode == "pt" and K > 2 and robots:
        # the exact Jacobian: LM needs the derivative of h (GBP with the paper's
        # Jacobian, eq. 5, has a fixed point that is not an optimum of this cost)
        tracking = config.tracking_factor(
            [r.path for r in robots],
            jacobian="exact",
            switch=TrackingFactor.switch,  # segments are fixed here: the factor's default
        )
    for i, r in enumerate(robots):
        mu = r.mean if means is None else means[i]
        key = [variable_key(r.rid, k, K) for k in range(K)]
        for k in range(K):
            values.insert(key[k], np.asarray(mu[k], dtype=float))
        graph.add(kinds.pose.custom_factor([key[0]], target=r.state))
        graph.add(kinds.pose.custom_factor([key[K - 1]], target=r.horizon))
        for k in range(K - 1):
            graph.add(kinds.dynamics.custom_factor([key[k], key[k + 1]], dt=np.float64(dts[k])))
        if kinds.obstacle is not None:
            for k in range(1, K - 1):
                graph.add(kinds.obstacle.custom_factor([key[k]]))
        if tracking is not None:
            for k in range(1, K - 1):
                graph.add(
                    tracking.custom_factor(
                        [key[k]], path=np.int64(i), segment=np.int64(r.segments[k])
                    )
                )
    if len(robots) > 1:
        pos = np.stack([r.state[:2] for r in robots])
        for i, j in cKDTree(pos).query_pairs(config.planning.r_comms):
            ds = kinds.inter.safety_distance(
                robots[i].radius, robots[j].radius, config.planning.safety_multiplier
            )
            for k in range(1, K):
                graph.add(
                    kinds.inter.custom_factor(
                        [variable_key(robots[i].rid, k, K), variable_key(robots[j].rid, k, K)],
                        d_safe=np.float64(ds),
                    )
                )
    return graph, values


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
