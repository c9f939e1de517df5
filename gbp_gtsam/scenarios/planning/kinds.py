"""The factor kinds of the robots' horizon graphs, built once from the planner's config.

The batched planner (:mod:`gbp_gtsam.scenarios.planning.batched`) and the centralised joint
graph (:mod:`gbp_gtsam.scenarios.planning.joint`) use the same kinds, so GBP and
Levenberg–Marquardt solve the same problem.
"""

from __future__ import annotations

from dataclasses import dataclass

from gbp_gtsam.factors import (
    DistanceField,
    DynamicsFactor,
    InterRobotFactor,
    ObstacleFactor,
    PoseFactor,
    SeenInterRobot,
)
from gbp_gtsam.scenarios.planning.config import PlannerConfig


@dataclass(frozen=True)
class PlanningKinds:
    """The kinds of one planner: pose anchors, dynamics, inter-robot (and its copy as a
    robot sees it over a radio link, ``seen``), obstacle (None without a map). The
    tracking factor depends on the robots' paths: see
    :meth:`PlannerConfig.tracking_factor`."""

    pose: PoseFactor
    dynamics: DynamicsFactor
    inter: InterRobotFactor
    seen: SeenInterRobot
    obstacle: ObstacleFactor | None

    @classmethod
    def from_config(
        cls, config: PlannerConfig, field: DistanceField | None = None
    ) -> PlanningKinds:
        """The kinds with ``config``'s noise levels and distances; the obstacle factor
        reads ``field`` (none without one)."""
        inter = InterRobotFactor(sigma=config.planning.sigma_inter_robot)
        obstacle = (
            ObstacleFactor(
                field,
                d_o=config.planning.obstacle_distance,
                sigma=config.planning.sigma_obstacle,
                offset=config.robots.radius if config.planning.obstacle_from == "edge" else 0.0,
            )
            if field is not None
            else None
        )
        return cls(
            PoseFactor(sigma=config.planning.sigma_pose),
            DynamicsFactor(sigma=config.planning.sigma_dynamics),
            inter,
            SeenInterRobot(inter),
            obstacle,
        )
