"""Summary statistics against hand computations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments.metrics import jain_index, settling_time_s
from experiments.stats import gain_percent, mean_ci


def test_mean_ci_uses_student_t():
    est = mean_ci([1.0, 2.0, 3.0])
    # t_{0.975, 2} = 4.302653; s = 1; half width = 4.302653 / sqrt(3)
    assert est.mean == pytest.approx(2.0)
    assert est.half_width == pytest.approx(4.302653 / math.sqrt(3), rel=1e-5)
    assert est.format() == "2.0 ± 2.5"


def test_mean_ci_single_and_empty():
    assert mean_ci([5.0]).format() == "5.0"
    assert mean_ci([]).format() == "n/a"
    assert mean_ci([float("nan"), 4.0, 6.0]).n == 2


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
