"""The paper's terms on a robot's horizon: obstacle, tracking and inter-robot factors.

With the anchors and the dynamics factors (the chain of
:class:`~gbp_gtsam.scenarios.planning.horizon.HorizonModel`) they are the planner of the
paper (section III): :func:`paper_terms` declares them from a configuration. Two need more
than constant params, and say so through :class:`HorizonTerm`'s hooks:

* :class:`TrackingTerm`: its kind holds the robots' global paths, each instance follows a
  segment of its robot's path that it advances (carried into the robots between
  timesteps), new robots' instances stay off for ``tracking_delay`` internal iterations,
  and the joint LM graph uses the derivative of ``h`` with the segments held fixed;
* :class:`InterRobotTerm`: one instance per linked pair and step, its safety distance from
  the two radii, sending nothing beyond it (its ``reach``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from gbp_gtsam.factors import (
    BlurredField,
    DistanceField,
    DynamicsFactor,
    FactorKind,
    InterRobotFactor,
    ObstacleFactor,
    PoseFactor,
    SeenInterRobot,
    TrackingFactor,
)
from gbp_gtsam.scenarios.config.params import PlanningSpec, TrackingSpec
from gbp_gtsam.scenarios.planning.config import PlannerConfig, tracking_factor
from gbp_gtsam.scenarios.planning.horizon import HorizonModel, HorizonRobot, HorizonTerm

Array = np.ndarray


@dataclass(frozen=True)
class TrackingTerm(HorizonTerm):
    """The tracking factor f_t on the interior variables (mode ``pt``; see the module
    docstring). :attr:`kind` is unused: the kind is built per set of robots from
    :attr:`spec`."""

    spec: TrackingSpec = TrackingSpec()

    def bind(self, robots: Sequence[HorizonRobot]) -> FactorKind:
        return tracking_factor(self.spec, [np.asarray(r.path, dtype=float) for r in robots])

    def reference(self, robots: Sequence[HorizonRobot]) -> FactorKind:
        # the exact Jacobian: LM needs the derivative of h (GBP with the paper's
        # Jacobian, eq. 5, has a fixed point that is not an optimum of this cost), and the
        # segments fixed (the factor's default switch rule; a joint graph does not advance)
        paths = [np.asarray(r.path, dtype=float) for r in robots]
        return tracking_factor(self.spec, paths, jacobian="exact", switch=TrackingFactor.switch)

    def instance_params(self, robots: Sequence[HorizonRobot], ks: Array) -> dict[str, Array]:
        segments = [np.asarray(r.segments)[ks] for r in robots]
        return {
            "path": np.repeat(np.arange(len(robots)), len(ks)),
            "segment": np.concatenate(segments) if segments else np.zeros(0, np.int64),
        }

    def keep(self, robots: Sequence[HorizonRobot], params: Mapping[str, Array]) -> None:
        if not robots:
            return
        seg = np.asarray(params["segment"]).reshape(len(robots), -1)
        n = seg.shape[1]
        for r, row in zip(robots, seg, strict=True):
            assert r.segments is not None  # (a robot following a path has its segments)
            r.segments[1 : 1 + n] = row


@dataclass(frozen=True)
class InterRobotTerm(HorizonTerm):
    """The inter-robot factor f_i between linked robots, ``d_safe = multiplier · (r_a +
    r_b) / 2`` (:meth:`InterRobotFactor.safety_distance`)."""

    multiplier: float = 2.2

    def copy(self, kind: FactorKind) -> FactorKind:
        assert isinstance(kind, InterRobotFactor)
        return SeenInterRobot(kind)  # the copy with the engine's fused rank-1 path

    def pair_params(self, radius_a: Array, radius_b: Array) -> dict[str, Array]:
        kind = self.kind
        assert isinstance(kind, InterRobotFactor)
        return {"d_safe": np.asarray(kind.safety_distance(radius_a, radius_b, self.multiplier))}


@lru_cache(maxsize=8)
def _blurred(field: DistanceField, blur: float, support: float, expansion: float) -> BlurredField:
    # (one image per map and setting: every robot of a distributed run builds its model)
    return BlurredField.from_distance_field(
        field, blur=blur, support=support, expansion=expansion
    )


def obstacle_potential(
    field: DistanceField, planning: PlanningSpec
) -> DistanceField | BlurredField:
    """What the obstacle factor reads (``planning.obstacle_field``): the map's distance
    field itself (``"sdf"``) or its blurred image (``"blurred_image"``, from
    ``obstacle_blur``, ``obstacle_blur_support`` and ``obstacle_expansion``)."""
    if planning.obstacle_field == "sdf":
        return field
    return _blurred(
        field, planning.obstacle_blur, planning.obstacle_blur_support,
        planning.obstacle_expansion,
    )


def paper_terms(config: PlannerConfig, field: DistanceField | None) -> tuple[HorizonTerm, ...]:
    """The paper's terms of ``config``: the obstacle factor (with ``field``), the tracking
    factor (mode ``pt``, with interior variables) and the inter-robot factor."""
    p, r = config.planning, config.robots
    terms: list[HorizonTerm] = []
    if field is not None:
        obstacle = ObstacleFactor(
            obstacle_potential(field, p),
            d_o=p.obstacle_distance,
            sigma=p.sigma_obstacle,
            offset=r.radius if p.obstacle_from == "edge" else 0.0,
        )
        terms.append(HorizonTerm("obstacle", "interior", obstacle, damping=p.obstacle_damping))
    K = int(config.timesteps()[1].size)
    if config.run.mode == "pt" and K > 2:
        # (the term's kind holds the settings; bind() builds the robots' own from their paths)
        base = tracking_factor(config.tracking, [np.array([[0.0, 0.0], [1.0, 0.0]])])
        terms.append(
            TrackingTerm(
                "tracking", "interior", base, delay=config.tracking.tracking_delay,
                spec=config.tracking,
            )
        )
    inter = InterRobotFactor(sigma=p.sigma_inter_robot)
    terms.append(
        InterRobotTerm(
            "inter_robot", "pairs", inter, damping=p.inter_robot_damping, reach="d_safe",
            multiplier=p.safety_multiplier,
        )
    )
    return tuple(terms)


def horizon_model(config: PlannerConfig, field: DistanceField | None = None) -> HorizonModel:
    """The horizon model of ``config``: the paper's anchors, dynamics and terms (obstacle
    with ``field``, tracking in mode ``pt``, inter-robot) and then ``planning.factors``."""
    p = config.planning
    user = tuple(HorizonTerm.of(f) for f in p.factors)
    return HorizonModel(
        PoseFactor(sigma=p.sigma_pose),
        DynamicsFactor(sigma=p.sigma_dynamics),
        (*paper_terms(config, field), *user),
    )
