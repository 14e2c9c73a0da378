"""The smooth capacity model and its gap fitted to the GMSK curve."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_env.radio import (
    ChannelParams,
    capacity_bps,
    capacity_sinr_derivative,
    fit_gap,
    shannon_capacity_bps,
    sinr_for_packet_error_rate,
)


def test_capacity_by_hand() -> None:
    params = ChannelParams()  # W = 250 kHz, R_b = 250 kbit/s
    gap = 10.0
    sinr = np.array([0.0, 5.0, 10.0, 30.0])
    # 0 -> 0; 5: 250e3·log2(1.5) = 146 240.625; 10: log2(2) = 1 -> exactly the cap; 30: capped
    expected = [0.0, 146240.625180, 250e3, 250e3]
    np.testing.assert_allclose(shannon_capacity_bps(sinr, gap, params), expected, rtol=1e-10)
    # float32 path: within 0.05 bit/s absolute and 1e-6 relative
    np.testing.assert_allclose(shannon_capacity_bps(sinr, gap, params, dtype=np.float32), expected, rtol=1e-6)
    wide = ChannelParams(capacity_bandwidth_hz=500e3)
    # 500e3·log2(1.5) = 292 481 > R_b: capped at 250 kbit/s; at SINR 1: 500e3·log2(1.1) = 68 751.76
    np.testing.assert_allclose(shannon_capacity_bps([5.0, 1.0], gap, wide), [250e3, 68751.7619], rtol=1e-8)


def test_capacity_derivative_by_hand() -> None:
    params = ChannelParams()
    # d/ds W·log2(1 + s/Γ) = W/(ln 2·(Γ + s)): at s = 5, Γ = 10: 250e3/(0.693147·15) = 24 044.9
    np.testing.assert_allclose(capacity_sinr_derivative([5.0, 20.0], 10.0, params), [24044.917, 0.0], rtol=1e-6)


def _gmsk_goodput_by_hand(sinr: float) -> float:
    ebn0 = sinr * 2.0 * 10 ** (-0.3)
    pb = 0.5 * math.erfc(math.sqrt(0.75 * ebn0))
    return 250e3 * (1.0 - pb) ** 8192


def test_fitted_gap_and_its_stated_error() -> None:
    params = ChannelParams()
    fit = fit_gap(params)
    # the model reaches R_b at SINR = Γ (W = R_b); a sensible Γ lies between the 50 % PER point
    # (9.73 dB) and the top of the cliff (18 dB)
    assert 10 * math.log10(float(sinr_for_packet_error_rate(0.5, params))) < fit.gap_db < 18.0
    assert fit.gap_db == pytest.approx(13.67, abs=0.02)
    # recompute the error on the documented grid (−5 … 25 dB, 0.01 dB) by hand
    errors = []
    for sinr_db in np.arange(-5.0, 25.0 + 0.005, 0.01):
        s = 10 ** (sinr_db / 10)
        model = min(250e3 * math.log2(1.0 + s / fit.gap_linear), 250e3)
        errors.append(model - _gmsk_goodput_by_hand(s))
    errors = np.array(errors)
    assert fit.max_error_bps == pytest.approx(np.max(np.abs(errors)), rel=1e-6)
    assert fit.rms_error_bps == pytest.approx(np.sqrt(np.mean(errors**2)), rel=1e-6)
    # the stated accuracy of the smooth model against the GMSK truth
    assert fit.max_error_bps < 95e3  # worst at the foot of the cliff (model ramps, truth is 0)
    assert fit.rms_error_bps < 37e3
    # least squares: moving the gap either way makes the fit worse
    grid = 10 ** (np.arange(-5.0, 25.0 + 0.005, 0.01) / 10)
    goodput = np.array([_gmsk_goodput_by_hand(s) for s in grid])
    sse = float(errors @ errors)
    for shift_db in (-0.05, 0.05):
        gap = 10 ** ((fit.gap_db + shift_db) / 10)
        model = np.minimum(250e3 * np.log2(1.0 + grid / gap), 250e3)
        assert float((model - goodput) @ (model - goodput)) > sse


def test_fit_is_cached_and_used_by_capacity_bps() -> None:
    params = ChannelParams()
    assert fit_gap(params) is fit_gap(ChannelParams())
    np.testing.assert_allclose(capacity_bps([fit_gap(params).gap_linear], params), [250e3], rtol=1e-12)
