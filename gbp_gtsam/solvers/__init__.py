"""Solvers: batched GBP, the centralised LM reference, and their comparison."""

from gbp_gtsam.solvers.compare import Comparison, compare
from gbp_gtsam.solvers.engine import EngineOptions, GBPDivergenceError, GBPEngine
from gbp_gtsam.solvers.gbp import GBPConfig, solve_gbp
from gbp_gtsam.solvers.graph import FactorGroup, Variables, analyse
from gbp_gtsam.solvers.lm import LMConfig, solve_lm
from gbp_gtsam.solvers.outer import GBPLMConfig, solve_gbp_lm
from gbp_gtsam.solvers.result import IterationRecord, SolveResult
from gbp_gtsam.solvers.sweeps import FactorSchedule, ResidualPriority, TreeSweep

__all__ = [
    "Comparison",
    "EngineOptions",
    "FactorGroup",
    "FactorSchedule",
    "GBPConfig",
    "GBPDivergenceError",
    "GBPEngine",
    "GBPLMConfig",
    "IterationRecord",
    "LMConfig",
    "ResidualPriority",
    "SolveResult",
    "TreeSweep",
    "Variables",
    "analyse",
    "compare",
    "solve_gbp",
    "solve_gbp_lm",
    "solve_lm",
]
