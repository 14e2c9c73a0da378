"""Mean and 95 % confidence interval over seeds (Student t), and gains between schemes."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

CONFIDENCE = 0.95


@dataclass(frozen=True)
class Estimate:
    """Mean of ``n`` values with the half-width of its two-sided t confidence interval (NaN for n < 2)."""

    mean: float
    half_width: float
    n: int

    def format(self, scale: float = 1.0, digits: int = 1) -> str:
        if self.n == 0 or not math.isfinite(self.mean):
            return "n/a"
        mean = round(self.mean / scale, digits) + 0.0  # + 0.0: no "-0.0"
        if self.n < 2 or not math.isfinite(self.half_width):
            return f"{mean:.{digits}f}"
        return f"{mean:.{digits}f} ± {self.half_width / scale:.{digits}f}"


def mean_ci(values: Sequence[float], confidence: float = CONFIDENCE) -> Estimate:
    """t-distribution CI: mean ± t_{(1+c)/2, n-1}·s/√n, s the sample standard deviation."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = len(x)
    if n == 0:
        return Estimate(float("nan"), float("nan"), 0)
    if n == 1:
        return Estimate(float(x[0]), float("nan"), 1)
    sem = float(np.std(x, ddof=1)) / math.sqrt(n)
    return Estimate(float(np.mean(x)), float(stats.t.ppf(0.5 + confidence / 2.0, n - 1)) * sem, n)


def gain_percent(value: float, reference: float) -> float:
    """Relative gain of ``value`` over ``reference`` in percent (NaN when the reference is not > 0)."""
    if not (math.isfinite(value) and math.isfinite(reference)) or reference <= 0:
        return float("nan")
    return 100.0 * (value - reference) / reference
