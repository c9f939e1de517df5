"""Factor kinds: each written once, vectorised, yielding a CustomFactor and a GBP kernel."""

from gbp_gtsam.factors.kind import (
    FactorKind,
    FactorShapeError,
    Linearization,
    kind_of,
    noise_model_from_information,
)

__all__ = [
    "FactorKind",
    "FactorShapeError",
    "Linearization",
    "kind_of",
    "noise_model_from_information",
]
