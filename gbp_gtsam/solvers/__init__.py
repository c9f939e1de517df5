"""Solvers: batched GBP, the centralised LM reference, and their comparison."""

from gbp_gtsam.solvers.compare import Comparison, compare
from gbp_gtsam.solvers.lm import LMConfig, solve_lm
from gbp_gtsam.solvers.result import IterationRecord, SolveResult

__all__ = ["Comparison", "IterationRecord", "LMConfig", "SolveResult", "compare", "solve_lm"]
