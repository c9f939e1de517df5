"""Factor kinds: each written once, vectorised, yielding a CustomFactor and a GBP kernel."""

from gbp_gtsam.factors.blurred_field import BlurredField
from gbp_gtsam.factors.builtin import (
    BearingKind,
    BearingRangeKind,
    BetweenKind,
    PriorKind,
    RangeKind,
    translate,
)
from gbp_gtsam.factors.distance_field import DistanceField
from gbp_gtsam.factors.dynamics import DynamicsFactor
from gbp_gtsam.factors.inter_robot import InterRobotFactor
from gbp_gtsam.factors.inter_robot_seen import SeenInterRobot
from gbp_gtsam.factors.kind import (
    FactorKind,
    FactorShapeError,
    Linearization,
    kind_of,
    noise_model_from_information,
    numeric_jacobians,
)
from gbp_gtsam.factors.obstacle import ObstacleFactor
from gbp_gtsam.factors.pose import PoseFactor
from gbp_gtsam.factors.tracking import TrackingFactor

__all__ = [
    "BearingKind",
    "BearingRangeKind",
    "BetweenKind",
    "BlurredField",
    "DistanceField",
    "DynamicsFactor",
    "FactorKind",
    "FactorShapeError",
    "InterRobotFactor",
    "Linearization",
    "ObstacleFactor",
    "PoseFactor",
    "PriorKind",
    "RangeKind",
    "SeenInterRobot",
    "TrackingFactor",
    "kind_of",
    "noise_model_from_information",
    "numeric_jacobians",
    "translate",
]
