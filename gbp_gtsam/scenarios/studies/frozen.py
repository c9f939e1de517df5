"""GBP at a frozen planner state: does it reach the joint optimum, and how fast?

At a planner state (the robots' current states, horizon anchors, links and tracking
segments at one timestep), the distributed GBP of that timestep is run for many iterations
without moving anything, from zero messages, and compared after every iteration with the
centralised optimum of the *same* graph: ``solve_lm`` on the joint graph of all robots
(:meth:`Simulator.joint_graph`, one inter-robot factor per pair). This separates two
questions that a normal run mixes: whether GBP's fixed point is the global optimum (here)
and how close a fixed budget of iterations per timestep gets while the state moves (the
``record_gap`` of a run).

Iteration ``n`` is ``n`` internal passes and ``n`` external passes (``T_I = T_E = n``,
interleaved); radios are all on. The joint optimum is the one LM finds starting from GBP's
last means (the problem is not convex: it is the optimum nearest GBP's answer), with the
tracking segments GBP ended with. PT states should use the exact tracking Jacobian: with the
paper's eq. 5 (not a derivative) GBP's fixed point is not an optimum of any cost.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from gbp_gtsam.scenarios.planning.batched import TeamEngine
from gbp_gtsam.scenarios.planning.joint import solve_joint
from gbp_gtsam.scenarios.planning.terms import horizon_model
from gbp_gtsam.scenarios.simulation.simulator import Simulator

Array = np.ndarray


#: Planner settings a Simulator reads once, when it is built.
_BUILT_IN = frozenset(
    {
        "radius",
        "v_target",
        "horizon",
        "sigma_pose",
        "sigma_dynamics",
        "sigma_inter_robot",
        "sigma_obstacle",
        "obstacle_distance",
        "seed",
        "guard_speed_factor",
        "guard_margin",
    }
)


@dataclass(frozen=True)
class FrozenRun:
    """Gaps between GBP at a frozen state and the joint optimum of that state.

    Attributes:
        iterations: ``(n,)`` iteration counts ``1 .. n``.
        position_gap: ``(n,)`` largest |GBP − LM| of any horizon position after each
            iteration, m.
        velocity_gap: ``(n,)`` the same of the velocities, m/s.
        means: ``(N, K, 4)`` GBP's means after the last iteration.
        optimum: ``(N, K, 4)`` the joint LM optimum.
    """

    iterations: Array
    position_gap: Array
    velocity_gap: Array
    means: Array
    optimum: Array

    @property
    def final_gap(self) -> float:
        """The position gap after the last iteration (m)."""
        return float(self.position_gap[-1])


def frozen_copy(sim: Simulator, **config: object) -> Simulator:
    """A copy of ``sim`` at its current state, with ``config`` changes (any
    :class:`PlannerConfig` field) and no messages: its next solve starts afresh."""
    fixed = sorted(set(config) & _BUILT_IN)
    if fixed:
        raise ValueError(
            f"frozen_copy cannot change {', '.join(fixed)}: the simulator built its horizon "
            "and factors from them (make a new Simulator)"
        )
    # everything but the batched engine, which is replaced below (copying it is wasted)
    s = copy.deepcopy(sim, memo={id(sim.team): None})
    changes = {"internal_iterations": 1, "external_iterations": 1, "comms_failure": 0.0,
               "record_gap": False, **config}
    s.cfg = s.cfg.replace(**changes)
    # the model anew (the tracking factor's settings may have changed), the same kinds
    # otherwise: the sigmas and distances the simulator built its factors from are fixed
    s.model = horizon_model(s.cfg, s.field)
    s.team = TeamEngine(s.cfg, s.model, s.dts)  # no messages: the next solve starts afresh
    return s


def run_frozen(sim: Simulator, iterations: int, **config: object) -> FrozenRun:
    """Run GBP at ``sim``'s current state for ``iterations`` (internal + external pass
    pairs) and compare every iterate with the joint optimum; ``config``: planner settings
    (e.g. ``damping=0.5``, ``inter_robot_damping=0.5``, ``tracking_jacobian="exact"``).
    ``sim`` itself is not changed."""
    if iterations < 1:
        raise ValueError(f"iterations must be >= 1, got {iterations}")
    s = frozen_copy(sim, **config)
    if not s.robots:
        raise ValueError("the simulator has no robots")
    s.radio = np.ones(len(s.robots), dtype=bool)
    links = s.current_links()
    history = []
    for _ in range(iterations):
        means = s.team.solve(s.robots, links)
        for r, mu in zip(s.robots, means, strict=True):
            r.mean = mu  # as plan() does: the next pass starts from these means
        history.append(means)
    means = history[-1]  # (the robots keep the segments GBP ended with: the joint graph's)
    graph, values = s.joint_graph(means)
    optimum = s.means_from_values(solve_joint(graph, values))
    stack = np.stack(history)  # (n, N, K, 4)
    diff = np.abs(stack - optimum[None])
    return FrozenRun(
        iterations=np.arange(1, iterations + 1),
        position_gap=diff[..., :2].max(axis=(1, 2, 3)),
        velocity_gap=diff[..., 2:].max(axis=(1, 2, 3)),
        means=means,
        optimum=optimum,
    )
