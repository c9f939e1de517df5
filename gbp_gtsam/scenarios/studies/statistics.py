"""The statistics the reports print: mean and sample std, the 95 % confidence half-width of
a mean over runs, and the seeds of a study."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np


def number(x: Any) -> float:
    """A float, NaN for None."""
    return math.nan if x is None else float(x)


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof 1, as magics' ``statistics.stdev``; NaN for
    fewer than two values). None and NaN values are left out."""
    v = np.array([x for x in values if x is not None and not math.isnan(x)], float)
    if not len(v):
        return math.nan, math.nan
    return float(v.mean()), (float(v.std(ddof=1)) if len(v) > 1 else math.nan)


def over_runs(values: Sequence[float]) -> tuple[float, float, float]:
    """Mean, sample std and the half-width of the 95 % confidence interval of the mean
    (Student's t with ``n - 1`` degrees of freedom) of per-run values; NaN where undefined."""
    from scipy.stats import t as student_t

    mean, sd = mean_std(values)
    n = sum(x is not None and not math.isnan(x) for x in values)
    if n < 2:
        return mean, sd, math.nan
    return mean, sd, float(student_t.ppf(0.975, n - 1) * sd / math.sqrt(n))


#: the most seeds (runs per setting) a study's ``cases`` builds: beyond it a typo such as
#: ``seeds=10**9`` would build billions of cases before anything could refuse them
MAX_SEEDS = 10_000


def count_or_default(value: int | None, default: int, what: str, study: str) -> int:
    """``value`` (None: ``default``) as a count of seeds or robots: an integer >= 1, seeds
    at most :data:`MAX_SEEDS`.

    Raises:
        ValueError: naming the study, the argument and its accepted range (``0``, a negative
            count, a bool or a float are refused, not read as "the default").
    """
    if value is None:
        return default
    upper = MAX_SEEDS if what == "seeds" else None
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= 1
    if not ok or (upper is not None and value > upper):
        bound = f" and <= {upper:,} (MAX_SEEDS)" if upper is not None else ""
        raise ValueError(f"{study}: {what} = {value!r}: expected an integer >= 1{bound}")
    return int(value)


def seed_list(n: int, paper: Sequence[int] | None = None) -> list[int]:
    """``n`` seeds: the paper's list first (if given), then 0, 1, 2, ... not yet used."""
    out = list(paper or [])[:n]
    k = 0
    while len(out) < n:
        if k not in out:
            out.append(k)
        k += 1
    return out
