"""Compare a solve (e.g. GBP) with a reference solve (e.g. :func:`solve_lm`).

Three figures, each per key and summarised over keys:

* **mean difference**: the norm of ``reference.values.localCoordinates(result.values)``
  for each key, i.e. the tangent-space distance between the two means (units of the
  variable's tangent space: metres, radians, ...);
* **variance ratio**: ``diag(Σ_result) / diag(Σ_reference)`` per tangent direction
  (1 = same marginal variance, < 1 = the result is overconfident);
* **cost gap**: graph error at the result minus graph error at the reference
  (>= 0 when the reference is the optimum).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import gtsam
import numpy as np

from gbp_gtsam.solvers.result import SolveResult

_DEFAULT_ROWS = 20


def _fmt(key: int) -> str:
    return gtsam.DefaultKeyFormatter(int(key))


def _json_float(x: float) -> float | None:
    """JSON has no NaN/inf: non-finite numbers become ``None``."""
    x = float(x)
    return x if math.isfinite(x) else None


def _num(x: float) -> str:
    return f"{x:.3e}" if math.isfinite(x) else str(x)


@dataclass(frozen=True)
class Comparison:
    """Result of :func:`compare`. Per-key tuples follow :attr:`keys`.

    Attributes:
        keys: the compared keys (sorted).
        mean_differences: ``(K,)`` tangent-space norm of the mean difference per key.
        max_mean_difference: largest of :attr:`mean_differences`.
        rms_mean_difference: ``sqrt(mean(mean_differences**2))``.
        worst_key: the key with the largest mean difference (None if no keys).
        variance_ratios: per key, ``(d,)`` ratios ``diag(Σ_result) / diag(Σ_reference)``
            (0/0 counts as 1, x/0 as inf); None when either side has no marginals.
        variance_ratio_min, variance_ratio_median, variance_ratio_max: over all
            tangent directions of all keys (``nan`` without marginals).
        result_cost, reference_cost: graph errors ``sum 0.5 |e|^2_Σ`` of both.
        cost_gap: ``result_cost - reference_cost``.
        result_solver, reference_solver: the solvers' names.
    """

    keys: tuple[int, ...]
    mean_differences: tuple[float, ...]
    max_mean_difference: float
    rms_mean_difference: float
    worst_key: int | None
    variance_ratios: tuple[tuple[float, ...], ...] | None
    variance_ratio_min: float
    variance_ratio_median: float
    variance_ratio_max: float
    result_cost: float
    reference_cost: float
    cost_gap: float
    result_solver: str = ""
    reference_solver: str = ""

    def table(self, max_rows: int | None = _DEFAULT_ROWS) -> str:
        """Aligned text table: a summary, then one row per key.

        Args:
            max_rows: show only this many keys, those with the largest mean
                difference (in key order); None shows every key.
        """
        title = f"{self.result_solver or 'result'} vs {self.reference_solver or 'reference'}"
        summary = [
            ("keys", str(len(self.keys))),
            ("max mean difference", _num(self.max_mean_difference)),
            ("rms mean difference", _num(self.rms_mean_difference)),
            ("worst key", "-" if self.worst_key is None else _fmt(self.worst_key)),
            (
                "variance ratio min/median/max",
                " / ".join(
                    f"{x:.4g}"
                    for x in (
                        self.variance_ratio_min,
                        self.variance_ratio_median,
                        self.variance_ratio_max,
                    )
                ),
            ),
            ("cost (result, reference)", f"{_num(self.result_cost)}, {_num(self.reference_cost)}"),
            ("cost gap", _num(self.cost_gap)),
        ]
        width = max(len(name) for name, _ in summary)
        lines = [title] + [f"  {name:<{width}}  {value}" for name, value in summary]

        shown = list(range(len(self.keys)))
        if max_rows is not None and len(shown) > max_rows:
            worst = np.argsort(-np.asarray(self.mean_differences), kind="stable")[:max_rows]
            shown = sorted(int(i) for i in worst)
        header = ("key", "mean diff", "var ratio min", "var ratio max")
        rows = []
        for i in shown:
            ratios = None if self.variance_ratios is None else self.variance_ratios[i]
            rows.append(
                (
                    _fmt(self.keys[i]),
                    _num(self.mean_differences[i]),
                    "-" if not ratios else f"{min(ratios):.4g}",
                    "-" if not ratios else f"{max(ratios):.4g}",
                )
            )
        widths = [max(len(r[c]) for r in [header, *rows]) for c in range(len(header))]
        lines.append("")
        lines.append("  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True)))
        lines.extend("  ".join(v.rjust(w) for v, w in zip(r, widths, strict=True)) for r in rows)
        if len(shown) < len(self.keys):
            lines.append(f"({len(self.keys) - len(shown)} keys with smaller differences not shown)")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.table()

    def to_dict(self) -> dict[str, object]:
        """JSON-serialisable dict; keys formatted with ``gtsam.DefaultKeyFormatter``,
        non-finite numbers as ``None``."""
        per_key = {}
        for i, key in enumerate(self.keys):
            entry: dict[str, object] = {"mean_difference": _json_float(self.mean_differences[i])}
            if self.variance_ratios is not None:
                entry["variance_ratio"] = [_json_float(r) for r in self.variance_ratios[i]]
            per_key[_fmt(key)] = entry
        return {
            "result_solver": self.result_solver,
            "reference_solver": self.reference_solver,
            "n_keys": len(self.keys),
            "max_mean_difference": _json_float(self.max_mean_difference),
            "rms_mean_difference": _json_float(self.rms_mean_difference),
            "worst_key": None if self.worst_key is None else _fmt(self.worst_key),
            "variance_ratio": {
                "min": _json_float(self.variance_ratio_min),
                "median": _json_float(self.variance_ratio_median),
                "max": _json_float(self.variance_ratio_max),
            },
            "result_cost": _json_float(self.result_cost),
            "reference_cost": _json_float(self.reference_cost),
            "cost_gap": _json_float(self.cost_gap),
            "keys": per_key,
        }


def _has_marginals(result: SolveResult) -> bool:
    return result.covariance_fn is not None or bool(result.covariances)


def _variance_ratio(result_var: np.ndarray, reference_var: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = result_var / reference_var
    both_zero = (result_var == 0.0) & (reference_var == 0.0)
    return np.where(both_zero, 1.0, ratio)


def _chosen_keys(
    result: SolveResult, reference: SolveResult, keys: Sequence[int] | None
) -> list[int]:
    """The sorted keys to compare (``keys``, default all) after checking that both results
    hold the same keys and that ``keys`` are among them.

    Raises:
        ValueError: naming the keys held by one result only, or the unknown ``keys``.
    """
    ref_keys = {int(k) for k in reference.values.keys()}
    res_keys = {int(k) for k in result.values.keys()}
    if ref_keys != res_keys:
        only_ref = ", ".join(_fmt(k) for k in sorted(ref_keys - res_keys)[:10])
        only_res = ", ".join(_fmt(k) for k in sorted(res_keys - ref_keys)[:10])
        raise ValueError(
            f"results hold different keys: only in reference [{only_ref}], "
            f"only in result [{only_res}]"
        )
    if keys is None:
        return sorted(ref_keys)
    chosen = sorted({int(k) for k in keys})
    unknown = [k for k in chosen if k not in ref_keys]
    if unknown:
        raise ValueError(f"keys not in the results: {', '.join(_fmt(k) for k in unknown)}")
    return chosen


def _variance_ratios(
    result: SolveResult, reference: SolveResult, chosen: Sequence[int]
) -> tuple[tuple[float, ...], ...]:
    """Per key of ``chosen``, result / reference marginal variance per tangent direction.

    Raises:
        ValueError: naming a key whose covariances differ in dimension.
    """
    per_key = []
    for k in chosen:
        res_var = np.diag(np.atleast_2d(result.marginal_covariance(k)))
        ref_var = np.diag(np.atleast_2d(reference.marginal_covariance(k)))
        if res_var.shape != ref_var.shape:
            raise ValueError(
                f"marginal covariance of {_fmt(k)} has dimension {res_var.size} in the "
                f"result and {ref_var.size} in the reference"
            )
        per_key.append(tuple(float(r) for r in _variance_ratio(res_var, ref_var)))
    return tuple(per_key)


def compare(
    result: SolveResult,
    reference: SolveResult,
    graph: gtsam.NonlinearFactorGraph | None = None,
    *,
    variances: bool = True,
    keys: Sequence[int] | None = None,
) -> Comparison:
    """Compare ``result`` with ``reference`` (see the module docstring for the figures).

    Args:
        result: the solve under test (its means, and marginals if available).
        reference: the reference solve, e.g. :func:`solve_lm`.
        graph: if given, costs are ``graph.error(...)`` of both means; otherwise each
            result's ``final_error``.
        variances: compare marginal variances (needs marginals on both sides; may
            build ``gtsam.Marginals`` lazily).
        keys: restrict the per-key figures to these keys (default: all).

    Raises:
        ValueError: naming the keys if the two results do not hold the same keys.
    """
    chosen = _chosen_keys(result, reference, keys)
    local = reference.values.localCoordinates(result.values)
    diffs = np.array([np.linalg.norm(local.at(k)) for k in chosen], dtype=float)
    worst: int | None = None
    if diffs.size:
        max_diff = float(np.max(diffs))
        rms_diff = float(np.sqrt(np.mean(diffs**2)))
        worst = chosen[int(np.argmax(diffs))]
    else:
        max_diff = rms_diff = 0.0

    ratios: tuple[tuple[float, ...], ...] | None = None
    r_min = r_med = r_max = float("nan")
    if variances and _has_marginals(result) and _has_marginals(reference):
        ratios = _variance_ratios(result, reference, chosen)
        flat = np.array([r for rs in ratios for r in rs], dtype=float)
        if flat.size:
            r_min, r_med, r_max = (float(np.min(flat)), float(np.median(flat)), float(np.max(flat)))

    if graph is not None:
        result_cost = float(graph.error(result.values))
        reference_cost = float(graph.error(reference.values))
    else:
        result_cost, reference_cost = float(result.final_error), float(reference.final_error)

    return Comparison(
        keys=tuple(chosen),
        mean_differences=tuple(float(d) for d in diffs),
        max_mean_difference=max_diff,
        rms_mean_difference=rms_diff,
        worst_key=worst,
        variance_ratios=ratios,
        variance_ratio_min=r_min,
        variance_ratio_median=r_med,
        variance_ratio_max=r_max,
        result_cost=result_cost,
        reference_cost=reference_cost,
        cost_gap=result_cost - reference_cost,
        result_solver=result.solver,
        reference_solver=reference.solver,
    )
