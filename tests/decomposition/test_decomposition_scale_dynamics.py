"""The SCALE-tracking updates against their closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from decomposition.solvers import LogRateSolver, MessageLayout
from decomposition.solvers import scale_dynamics as sd
from swarm_env.radio.params import ChannelParams


def test_scale_bound_is_tight_at_the_anchor_and_below_elsewhere():
    z = np.logspace(-3, 3, 61)
    for z0 in (0.01, 0.3, 1.0, 20.0):
        alpha, beta = sd.scale_weights(math.log(z0))
        assert alpha == pytest.approx(z0 / (1 + z0))
        assert alpha * math.log(z0) + beta == pytest.approx(math.log1p(z0))
        assert np.all(alpha * np.log(z) + beta <= np.log1p(z) + 1e-12)


def test_surrogate_capacity_and_slope():
    alpha, beta = sd.scale_weights(0.0)  # z0 = 1: α = 1/2, β = ln 2
    cap = sd.surrogate_capacity(0.0, alpha, beta, 5e5, 2.5e5)
    assert cap == pytest.approx(min(5e5 / math.log(2) * math.log(2), 2.5e5))  # W·log2(2) = W, capped at R_b
    assert sd.surrogate_slope(alpha, cap, 5e5, 2.5e5) == 0.0  # capped: no power gain
    cap = sd.surrogate_capacity(math.log(0.1), *sd.scale_weights(math.log(0.1)), 5e5, 2.5e5)
    assert cap == pytest.approx(5e5 * math.log2(1.1))
    assert sd.surrogate_slope(0.1 / 1.1, cap, 5e5, 2.5e5) == pytest.approx(5e5 / math.log(2) / 11)


def test_price_rate_and_power_steps():
    assert sd.price_update(1.0, 3.0, 1.0, 0.4, 0.0, 10.0) == pytest.approx(math.exp(0.4))  # clipped at +1
    assert sd.price_update(1.0, 0.5, 1.0, 0.4, 0.0, 10.0) == pytest.approx(math.exp(-0.2))
    assert sd.price_update(5.0, 3.0, 1.0, 0.4, 0.0, 6.0) == 6.0  # ceiling
    assert sd.hop_damping(np.array([1, 3, 12]), 3.0).tolist() == [1.0, 1.0, 0.25]
    # full step to w/q, a quarter step in log
    assert sd.rate_update(1e4, 1e-4, 1.0, 1e3, 1e5, 1.0) == pytest.approx(1e4)
    assert sd.rate_update(1e4, 1e-3 / 16, 1.0, 1e3, 1e5, 0.25) == pytest.approx(1e4 * 16 ** 0.25 / 10 ** 0.25)
    assert sd.extrapolate(4.0, 2.0, 1.0) == pytest.approx(8.0)
    assert sd.extrapolate(4.0, 0.0, 1.0) == pytest.approx(4.0)  # no history
    lo, hi = math.log(1e-5), math.log(1e-2)
    y = math.log(1e-3)
    assert sd.power_step(y, 3.0, 1e3, 0.15, lo, hi) == pytest.approx(y + 0.15 * (3 - 1) / (3 + 1))
    assert sd.power_step(y, 0.0, 0.0, 0.15, lo, hi) == pytest.approx(y)
    assert sd.power_step(hi, 1.0, 0.0, 0.15, lo, hi) == pytest.approx(hi)  # projected


def test_solver_options_are_checked():
    layout = MessageLayout(2, 1)
    channel = ChannelParams()
    with pytest.raises(ValueError, match="dynamics: got 'fast'"):
        LogRateSolver(layout, channel, optimizes_power=True, rate_sessions=(), rate_limits_bps={}, dynamics="fast")
    with pytest.raises(ValueError, match="dynamics: 'scale' needs prices 'model'"):
        LogRateSolver(layout, channel, optimizes_power=True, rate_sessions=(), rate_limits_bps={}, prices="backlog",
                      dynamics="scale")
    with pytest.raises(ValueError, match="power_gain: got -1"):
        LogRateSolver(layout, channel, optimizes_power=True, rate_sessions=(), rate_limits_bps={}, power_gain=-1)
    default = LogRateSolver(layout, channel, optimizes_power=True, rate_sessions=(), rate_limits_bps={})
    assert default.dynamics == "scale"
    assert LogRateSolver(layout, channel, optimizes_power=True, rate_sessions=(), rate_limits_bps={},
                         prices="backlog").dynamics == "relaxed"
