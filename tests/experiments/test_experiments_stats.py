"""Summary statistics against hand computations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments.metrics import jain_index, settling_time_s
from experiments.report import column_domain, estimate, marks_legend
from experiments.stats import (
    FAILED_MARK,
    NEVER_SETTLES_MARK,
    bootstrap_ci,
    bootstrap_method_line,
    gain_percent,
    mean_ci,
)


def test_mean_ci_uses_student_t():
    est = mean_ci([1.0, 2.0, 3.0])
    # t_{0.975, 2} = 4.302653; s = 1; half width = 4.302653 / sqrt(3) = 2.484
    assert est.mean == pytest.approx(2.0)
    assert est.half_width == pytest.approx(4.302653 / math.sqrt(3), rel=1e-5)
    assert est.format() == "2.0 [-0.5, 4.5]"


def test_mean_ci_single_and_empty():
    assert mean_ci([5.0]).format() == "5.0"
    assert mean_ci([]).format() == FAILED_MARK  # no run at all
    assert mean_ci([float("nan"), 4.0, 6.0]).n == 2


# three seeds of a skewed bounded quantity: the t interval runs past the bounds (the issue's
# Jain 0.673 ± 0.703 and throughput CIs below 0), the bootstrap one must not
JAIN_SEEDS = [1.0, 0.35, 0.67]
THROUGHPUT_SEEDS_BPS = [0.0, 0.0, 90e3]


def test_the_t_interval_leaves_the_bounds_on_these_samples():
    jain, throughput = mean_ci(JAIN_SEEDS), mean_ci(THROUGHPUT_SEEDS_BPS)
    assert jain.low < 0.0 and jain.high > 1.0
    assert throughput.low < 0.0


@pytest.mark.parametrize("values, domain", [(JAIN_SEEDS, (0.0, 1.0)), (THROUGHPUT_SEEDS_BPS, (0.0, math.inf)),
                                            ([1.0, 1.0, 0.2, 1.0, 0.99, 0.97, 1.0], (0.0, 1.0)),
                                            ([0.0, 1e-3, 0.0, 0.0, 50.0], (0.0, math.inf))])
def test_a_bootstrap_interval_never_leaves_its_bounds(values, domain):
    est = bootstrap_ci(values, domain)
    assert domain[0] <= est.low <= est.mean <= est.high <= domain[1]
    assert min(values) <= est.low and est.high <= max(values)  # a resampled mean stays within the values
    assert est.low < est.high


def test_bootstrap_with_three_seeds_is_their_range_and_is_reproducible():
    # all-min and all-max resamples each have probability 1/27 > 2.5 %: the interval is [min, max]
    est = bootstrap_ci(JAIN_SEEDS, (0.0, 1.0))
    assert (est.low, est.high) == (0.35, 1.0)
    assert est.mean == pytest.approx(np.mean(JAIN_SEEDS))
    many = np.linspace(0.0, 1.0, 40) ** 3
    assert bootstrap_ci(many, (0.0, 1.0)) == bootstrap_ci(many, (0.0, 1.0))  # fixed seed
    wide, narrow = bootstrap_ci(many, (0.0, 1.0)), bootstrap_ci(many, (0.0, 1.0), confidence=0.5)
    assert wide.low < narrow.low < narrow.high < wide.high


def test_bootstrap_clips_values_outside_the_domain_and_checks_its_arguments():
    est = bootstrap_ci([1.3, 0.9, 1.1], (0.0, 1.0))  # values past the stated bound (a bug upstream)
    assert est.high <= 1.0
    with pytest.raises(ValueError, match="domain"):
        bootstrap_ci([1.0, 2.0], (1.0, 0.0))
    with pytest.raises(ValueError, match="confidence"):
        bootstrap_ci([1.0, 2.0], confidence=1.5)


def test_report_columns_know_their_domains():
    assert column_domain("jain_fairness") == (0.0, 1.0)
    assert column_domain("throughput_bps")[0] == 0.0 and column_domain("session3_throughput_bps")[0] == 0.0
    assert column_domain("objective_value") == (-math.inf, math.inf)
    summaries = [{"jain_fairness": v} for v in JAIN_SEEDS]
    assert estimate(summaries, "jain_fairness").format(1, 3) == "0.673 [0.350, 1.000]"
    assert "percentile bootstrap" in bootstrap_method_line() and "10,000 resamples" in bootstrap_method_line()


def test_marks_tell_a_failed_cell_from_a_run_that_never_settles():
    never = [{"settle_s": float("nan")}, {"settle_s": None}]
    assert estimate(never, "settle_s").format(1, 1, NEVER_SETTLES_MARK) == NEVER_SETTLES_MARK
    assert estimate([], "settle_s", runs=3).format(1, 1, NEVER_SETTLES_MARK) == FAILED_MARK
    some = [{"settle_s": 12.0}, {"settle_s": float("nan")}, {"settle_s": 14.0}]
    assert estimate(some, "settle_s").format(1, 1, NEVER_SETTLES_MARK) == "13.0 [12.0, 14.0] (1 of 3 never settles)"
    partial = estimate([{"throughput_bps": 5e3}, {"throughput_bps": 7e3}], "throughput_bps", runs=3)
    assert partial.format(1e3) == "6.0 [5.0, 7.0] (1 of 3 failed)"
    assert estimate([{"jain_fairness": float("nan")}], "jain_fairness").format() == "n/a"
    legend = marks_legend(f"| {FAILED_MARK} | {NEVER_SETTLES_MARK} |")
    assert len(legend) == 2 and legend[0].startswith(f"`{FAILED_MARK}`")


def test_gain_and_fairness():
    assert gain_percent(152.0, 100.0) == pytest.approx(52.0)
    assert math.isnan(gain_percent(1.0, 0.0))
    assert jain_index(np.array([3.0, 3.0])) == pytest.approx(1.0)
    assert jain_index(np.array([6.0, 0.0])) == pytest.approx(0.5)


def test_settling_time():
    x = np.array([0, 0, 0, 0, 10, 10, 10, 10, 10, 10], dtype=float)
    # the 3-period mean of periods 5..7 is the first one within ±10 % of 10: it ends at 7 s
    assert settling_time_s(x, 1.0, window=3) == pytest.approx(7.0)
    assert settling_time_s(np.full(6, 4.0), 1.0, window=3) == pytest.approx(3.0)
    assert math.isnan(settling_time_s(np.array([0, 10, 0, 10, 0, 10.0]), 1.0, window=2))
