"""Noise floor: −174 dBm/Hz + 10·log10(B) + NF, plus background interference in watts."""

from __future__ import annotations

import pytest

from swarm_env.radio import ChannelParams, noise_w, thermal_noise_dbm, thermal_noise_w


def test_noise_floor_is_minus_109_dbm_at_500_khz_nf_8() -> None:
    params = ChannelParams(bandwidth_hz=500e3, noise_figure_db=8.0)
    # 10·log10(5e5) = 56.99 dB: −174 + 56.99 + 8 = −109.01 dBm
    assert thermal_noise_dbm(params) == pytest.approx(-109.0103, abs=1e-4)
    # 10^((−109.0103 − 30)/10) W = 1.2559e-14 W
    assert thermal_noise_w(params) == pytest.approx(1.2559e-14, rel=1e-4)
    assert noise_w(params) == thermal_noise_w(params)


def test_background_interference_adds_in_watts() -> None:
    params = ChannelParams(background_interference_dbm=-95.0)
    # −95 dBm = 3.1623e-13 W; plus 1.2559e-14 W thermal = 3.2879e-13 W (−94.83 dBm)
    assert noise_w(params) == pytest.approx(3.1623e-13 + 1.2559e-14, rel=1e-4)


def test_wider_band_and_worse_figure() -> None:
    params = ChannelParams(bandwidth_hz=1e6, noise_figure_db=5.0)
    # −174 + 60 + 5 = −109 dBm exactly
    assert thermal_noise_dbm(params) == pytest.approx(-109.0, abs=1e-9)
