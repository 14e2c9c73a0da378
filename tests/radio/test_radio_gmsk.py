"""GMSK goodput: the Murota–Hirade table, a point worked by hand, thresholds, the exact band."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_env.radio import (
    ChannelParams,
    bit_error_probability,
    gmsk_goodput_bps,
    goodput_band,
    murota_hirade_coefficient,
    packet_error_rate,
    packet_success_probability,
    sinr_for_packet_error_rate,
)


def _db(x: float) -> float:
    return 10.0 * math.log10(x)


def test_murota_hirade_table() -> None:
    assert murota_hirade_coefficient(0.25) == pytest.approx(0.68)
    assert murota_hirade_coefficient(0.35) == pytest.approx(0.75)
    # BT = 0.5, 1/BT = 2, between 1/0.35 = 2.857 (0.75) and 0 (MSK, 0.85): 0.85 − 0.10·2/2.857 = 0.78
    assert murota_hirade_coefficient(0.5) == pytest.approx(0.78)
    assert murota_hirade_coefficient(1e12) == pytest.approx(0.85, abs=1e-9)
    assert murota_hirade_coefficient(0.2) == pytest.approx(0.68)  # held below the table
    with pytest.raises(ValueError):
        murota_hirade_coefficient(0.0)


def test_one_point_by_hand() -> None:
    params = ChannelParams()  # B = 500 kHz, 2 sps -> R_b = 250 kbit/s; BT 0.35; 3 dB loss; 8192 bits
    sinr = 10.0  # 10 dB
    # Eb/N0 = SINR·B/R_b·10^(−0.3) = 10·2·0.501187 = 10.02374; a = 0.75
    ebn0 = 10.0 * 2.0 * 10 ** (-0.3)
    pb = 0.5 * math.erfc(math.sqrt(0.75 * ebn0))  # Q(√(2a·Eb/N0)) = ½erfc(√(a·Eb/N0)) = 5.275e-5
    per = 1.0 - (1.0 - pb) ** 8192  # = 0.3509
    assert bit_error_probability(sinr, params) == pytest.approx(pb, rel=1e-12)
    assert packet_error_rate(sinr, params) == pytest.approx(per, rel=1e-9)
    assert gmsk_goodput_bps(np.array([sinr]), params)[0] == pytest.approx(250e3 * (1.0 - per), rel=1e-9)
    assert per == pytest.approx(0.3509, abs=1e-4)  # 10 dB sits on the cliff: a third of packets lost


def test_thresholds_match_math_md() -> None:
    # MATH.md §1: PER 50/10/1 % at SINR 9.7/10.7/11.7 dB with the 3 dB loss, 6.7/7.7/8.7 coherent
    lossy = ChannelParams()
    coherent = ChannelParams(implementation_loss_db=0.0)
    for per, lossy_db, coherent_db in ((0.5, 9.7, 6.7), (0.1, 10.7, 7.7), (0.01, 11.7, 8.7)):
        assert _db(float(sinr_for_packet_error_rate(per, lossy))) == pytest.approx(lossy_db, abs=0.05)
        assert _db(float(sinr_for_packet_error_rate(per, coherent))) == pytest.approx(coherent_db, abs=0.05)
        # and the inverse really inverts the forward formula
        assert packet_error_rate(sinr_for_packet_error_rate(per, lossy), lossy) == pytest.approx(per, rel=1e-9)


def test_goodput_is_monotone_with_the_cliff_where_expected() -> None:
    params = ChannelParams()
    sinr_db = np.arange(-10.0, 30.0, 0.01)
    goodput = gmsk_goodput_bps(10 ** (sinr_db / 10), params)
    assert np.all(np.diff(goodput) >= 0.0)
    assert np.all(goodput[sinr_db <= 0.0] == 0.0)  # Pb ≈ 0.11 at 0 dB: (0.89)^8192 underflows
    assert np.all(goodput[sinr_db >= 18.0] == 250e3)  # 8192·Pb < 1e-17 from here on
    # from 1 % to 99 % of the raw rate (PER 99 % → 1 %) within 8.49 … 11.69 dB, a 3.2 dB cliff.
    # PER 99 %: Pb = 1 − 0.01^(1/8192) = 5.62e-4, Q⁻¹(Pb) = 3.256, Eb/N0 = 3.256²/1.5 = 7.07,
    # SINR = 7.07/(2·0.501) = 7.05 = 8.48 dB (first grid point above: 8.49)
    rising = sinr_db[(goodput > 0.01 * 250e3) & (goodput < 0.99 * 250e3)]
    assert rising.min() == pytest.approx(8.49, abs=0.015)
    assert rising.max() == pytest.approx(11.69, abs=0.015)


def test_band_shortcut_is_exact_to_the_formula() -> None:
    params = ChannelParams()
    lo, hi = goodput_band(params)
    assert _db(lo) == pytest.approx(0.655, abs=0.01)
    assert _db(hi) == pytest.approx(17.98, abs=0.01)
    rng = np.random.default_rng(0)
    # sparse path (few values above the band's bottom) and dense path (most above it)
    for low, high in ((-40.0, 5.0), (-5.0, 30.0)):
        sinr = 10 ** (rng.uniform(low, high, (200, 300)) / 10)
        sinr[0, :4] = [lo, np.nextafter(lo, np.inf), hi, np.nextafter(hi, 0)]
        full = 250e3 * packet_success_probability(sinr, params)
        np.testing.assert_array_equal(gmsk_goodput_bps(sinr, params), full)


def test_goodput_out_must_be_a_float64_c_array() -> None:
    with pytest.raises(ValueError, match="out"):
        gmsk_goodput_bps(np.ones((3, 3)), ChannelParams(), out=np.empty((3, 3), dtype=np.float32))
