"""gbp_gtsam: Gaussian belief propagation on GTSAM factor graphs.

The public surface, re-exported in this one place:

* factors: :class:`FactorKind` and the planning factors;
* solvers: :func:`solve_gbp`, :func:`solve_lm`, :func:`compare` and their configs;
* scenarios: maps, global planners and metrics (``gbp_gtsam.scenarios``);
* checks for your own factors: ``gbp_gtsam.testing``;
* batched Lie groups for kinds on poses: ``gbp_gtsam.lie``; graph pictures:
  ``gbp_gtsam.graph_viz``.
"""

from gbp_gtsam import _moved
from gbp_gtsam.factors import (
    DistanceField,
    DynamicsFactor,
    FactorKind,
    FactorShapeError,
    InterRobotFactor,
    ObstacleFactor,
    PoseFactor,
    TrackingFactor,
    kind_of,
)
from gbp_gtsam.solvers import (
    Comparison,
    GBPConfig,
    GBPDivergenceError,
    IterationRecord,
    LMConfig,
    ResidualPriority,
    SolveResult,
    TreeSweep,
    compare,
    solve_gbp,
    solve_lm,
)

__version__ = "0.1.0"

_moved.install()  # old module paths (before the application was cut into stages) still import

__all__ = [
    "Comparison",
    "DistanceField",
    "DynamicsFactor",
    "FactorKind",
    "FactorShapeError",
    "GBPConfig",
    "GBPDivergenceError",
    "InterRobotFactor",
    "IterationRecord",
    "LMConfig",
    "ObstacleFactor",
    "PoseFactor",
    "ResidualPriority",
    "SolveResult",
    "TrackingFactor",
    "TreeSweep",
    "compare",
    "kind_of",
    "solve_gbp",
    "solve_lm",
]
