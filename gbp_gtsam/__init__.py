"""gbp_gtsam: Gaussian belief propagation on GTSAM factor graphs.

The public surface is re-exported here; submodules are implementation detail.
"""

from gbp_gtsam.factors import FactorKind, FactorShapeError, kind_of
from gbp_gtsam.solvers import IterationRecord, SolveResult

__version__ = "0.1.0"

__all__ = [
    "FactorKind",
    "FactorShapeError",
    "IterationRecord",
    "SolveResult",
    "kind_of",
]
