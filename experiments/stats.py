"""Means over seeds with 95 % confidence intervals, the marks a table cell shows instead, and gains.

Two interval methods: `bootstrap_ci` (percentile bootstrap of the mean, fixed seed, clipped to the
quantity's domain) for the report's tables, since most of their quantities are bounded (throughput
>= 0, Jain fairness in [0, 1]) and a t interval runs past the bounds on a few skewed seeds; `mean_ci`
(Student t) where a symmetric interval is wanted for an unbounded quantity.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 0
UNBOUNDED: tuple[float, float] = (-math.inf, math.inf)

FAILED_MARK = "failed"  # no run of the cell finished: every one raised
NEVER_SETTLES_MARK = "never settles"  # a settling time that is undefined because the series never settled
NA_MARK = "n/a"  # a value that is undefined for another reason (e.g. the fairness of sessions that got nothing)
MARKS = (FAILED_MARK, NEVER_SETTLES_MARK, NA_MARK)


@dataclass(frozen=True)
class Estimate:
    """Mean of ``n`` finite values and its confidence interval [``low``, ``high``] (NaN for n < 2).

    ``undefined`` counts runs whose value was NaN (e.g. never settled), ``failed`` runs that never
    finished; they are not in the mean, and `format` says how many there were.
    """

    mean: float
    low: float
    high: float
    n: int
    undefined: int = 0
    failed: int = 0
    method: str = "bootstrap"

    @property
    def half_width(self) -> float:
        """Half the interval's width (NaN without an interval); the interval need not be symmetric."""
        return (self.high - self.low) / 2.0

    @property
    def runs(self) -> int:
        return self.n + self.undefined + self.failed

    def with_failed(self, failed: int) -> Estimate:
        """The same estimate, noting ``failed`` runs of its cell that never finished."""
        return replace(self, failed=max(0, int(failed)))

    def format(self, scale: float = 1.0, digits: int = 1, undefined: str = NA_MARK) -> str:
        """'mean [low, high]' in units of ``scale``; a mark when there is no mean: `FAILED_MARK` when no
        run finished, ``undefined`` (e.g. `NEVER_SETTLES_MARK`) when every finished run's value was NaN."""
        if self.n == 0 or not math.isfinite(self.mean):
            return undefined if self.undefined else FAILED_MARK
        text = _number(self.mean, scale, digits)
        if self.n >= 2 and math.isfinite(self.low) and math.isfinite(self.high):
            text += f" [{_number(self.low, scale, digits)}, {_number(self.high, scale, digits)}]"
        notes = [f"{k} of {self.runs} {mark}" for k, mark in ((self.undefined, undefined), (self.failed, FAILED_MARK))
                 if k]
        return f"{text} ({'; '.join(notes)})" if notes else text


def _number(value: float, scale: float, digits: int) -> str:
    return f"{round(value / scale, digits) + 0.0:.{digits}f}"  # + 0.0: no "-0.0"


def _finite(values: Sequence[float | None]) -> tuple[np.ndarray, int]:
    """The finite values, and how many were None or NaN."""
    kept = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return np.asarray(kept, dtype=float), len(values) - len(kept)


def bootstrap_ci(values: Sequence[float | None], domain: tuple[float, float] = UNBOUNDED,
                 confidence: float = CONFIDENCE, resamples: int = BOOTSTRAP_RESAMPLES,
                 seed: int = BOOTSTRAP_SEED) -> Estimate:
    """Percentile bootstrap of the mean: the (1 ± c)/2 quantiles of ``resamples`` means of n values
    drawn with replacement (a fixed ``seed``: the same report every time), clipped to ``domain``.

    Values are first clipped to ``domain`` (a rounding past a bound: Jain's index of equal rates can
    come out 1 + 1e-16). A resampled mean lies within the values' range, so the interval does too
    (enforced against rounding), hence within the domain. With few values it is about their range
    and covers less than ``confidence`` (3 seeds: exactly [min, max]).
    """
    lo_bound, hi_bound = domain
    if not lo_bound <= hi_bound:
        raise ValueError(f"domain: got {domain}; expected (low, high) with low <= high")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence: got {confidence}; expected a number in (0, 1)")
    x, undefined = _finite(values)
    x = np.clip(x, lo_bound, hi_bound)
    n = len(x)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0, undefined)
    mean = float(np.clip(np.mean(x), x.min(), x.max()))
    if n == 1:
        return Estimate(mean, math.nan, math.nan, 1, undefined)
    rng = np.random.default_rng(seed)
    chunk = max(1, 1_000_000 // n)  # bounded memory for large samples
    means = np.concatenate([x[rng.integers(0, n, size=(min(chunk, resamples - start), n))].mean(axis=1)
                            for start in range(0, resamples, chunk)])
    alpha = 1.0 - confidence
    low, high = np.clip(np.quantile(means, [alpha / 2.0, 1.0 - alpha / 2.0]), x.min(), x.max())
    return Estimate(mean, min(float(low), mean), max(float(high), mean), n, undefined)


def mean_ci(values: Sequence[float | None], confidence: float = CONFIDENCE) -> Estimate:
    """t-distribution CI: mean ± t_{(1+c)/2, n-1}·s/√n, s the sample standard deviation (unbounded)."""
    x, undefined = _finite(values)
    n = len(x)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0, undefined, method="t")
    if n == 1:
        return Estimate(float(x[0]), math.nan, math.nan, 1, undefined, method="t")
    mean = float(np.mean(x))
    half = float(stats.t.ppf(0.5 + confidence / 2.0, n - 1)) * float(np.std(x, ddof=1)) / math.sqrt(n)
    return Estimate(mean, mean - half, mean + half, n, undefined, method="t")


def bootstrap_method_line(confidence: float = CONFIDENCE) -> str:
    """How the tables' intervals were computed, for a report's protocol."""
    return (f"intervals: mean [{100 * confidence:.0f} % CI] over seeds, percentile bootstrap of the mean "
            f"({BOOTSTRAP_RESAMPLES:,} resamples, seed {BOOTSTRAP_SEED}) clipped to each quantity's range "
            "(throughput, power and times >= 0, Jain fairness in [0, 1]); with few seeds the interval is "
            "about the seeds' range and covers less than its nominal level (3 seeds: [min, max])")


def gain_percent(value: float, reference: float) -> float:
    """Relative gain of ``value`` over ``reference`` in percent (NaN when the reference is not > 0)."""
    if not (math.isfinite(value) and math.isfinite(reference)) or reference <= 0:
        return float("nan")
    return 100.0 * (value - reference) / reference
