"""SwarmControl's MAC-layer step, against values worked out by hand from its definition."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.sub_bands import band_values, choose_band

NOISE = 1e-12
ZETA = np.array([[1.0, 1e-3, 0.0], [1e-3, 1.0, 1e-3], [0.0, 1e-3, 1.0]])


def _values(received, other_links=(), busy=None, psi=2.0):
    # node 0 at 10 mW sends to node 1 (gain 1e-8: signal 1e-10 W) on band 0; node 2 is a neighbor
    return band_values(power_w=1e-2, current_band=0, receivers=[1], gain_to={1: 1e-8, 2: 1e-9},
                       received_w={1: np.asarray(received)}, own_weight={1: psi}, other_links=list(other_links),
                       busy=busy or {}, zeta=ZETA, noise_w=NOISE, decode_sinr=10 ** 1.07)


def test_values_are_the_own_log_sinr_less_the_log_sinr_each_band_takes_from_a_neighbors_link():
    signal = 1e-10
    # what node 1 hears per band: on band 0 its own signal plus 5e-12 of interference, band 1 noise
    # plus 1e-3 leakage of the signal, band 2 noise plus 1e-12
    received = [NOISE + signal + 5e-12, NOISE + 1e-3 * signal, NOISE + 1e-12]
    # a link received by node 2 on band 2 with weight ψ = 1 and price m = 1e11 per W, i.e. under
    # interference I = ψ/m = 1e-11 W; this node would add G(0→2)·p = 1e-11 W there on band 2
    # (doubling I: ln 2 of that link's utility) and 1e-3 of it on band 1
    value, score, allowed = _values(received, other_links=[(2, 2, 1e11, 0.0, 1.0)])
    own_i = [NOISE + 5e-12, NOISE, NOISE + 1e-12]  # the own contribution removed (ζ from band 0)
    harm = [0.0, math.log(1.0 + 1e-3), math.log(2.0)]  # ψ·ln((I + ζ(f, 2)·G·p) / I)
    expected = [2.0 * math.log(signal / own_i[f]) - harm[f] for f in range(3)]
    assert value == pytest.approx(expected, rel=1e-12)
    assert score.tolist() == [1.0, 1.0, 1.0] and allowed.all()  # own link decodes everywhere, nothing broken
    # band 1 is best by about ln(6) of own SINR over band 0: it switches in phase, not out of phase
    assert choose_band(0, value, score, allowed, 2.0, in_phase=True).band == 1
    assert choose_band(0, value, score, allowed, 2.0, in_phase=False).band == 0


def test_a_band_another_in_link_of_the_receiver_uses_is_ruled_out_and_decoding_comes_first():
    signal = 1e-10
    # band 0 is crushed (SINR 0 dB), band 1 quiet but taken by another in-link of node 1, band 2
    # decodes at 13 dB: band 2 although the harm it does (a ψ = 10 link under 1e-12 W that it would
    # take 10·ln 11 ≈ 24 from, against ≈ 6 of own gain) would make band 0 score higher on value
    received = [NOISE + signal + 1e-10, NOISE, NOISE + 4e-12]
    value, score, allowed = _values(received, other_links=[(2, 2, 1e13, 0.0, 10.0)], busy={1: {1}})
    assert score.tolist() == [0.0, 1.0, 1.0] and allowed.tolist() == [True, False, True]
    assert value[0] > value[2]
    assert choose_band(0, value, score, allowed, 2.0, in_phase=True).band == 2


def test_a_band_that_would_break_a_neighbors_decoding_link_loses_its_point():
    signal = 1e-10
    # band 2 is the quietest for the own link, but node 2 receives a link on band 2 with room for
    # 5e-12 W more, and this node would add G·p = 1e-9·1e-2 = 1e-11 there: band 2 scores 1 − 1 = 0;
    # on band 1 it adds 1e-3 of that (1e-14, within the room), so band 1 keeps its point
    received = [NOISE + signal + 5e-11, NOISE + 2e-12 + 1e-3 * signal, NOISE]
    value, score, allowed = _values(received, other_links=[(2, 2, 0.0, 5e-12, 0.0)])
    assert score.tolist() == [0.0, 1.0, 0.0]
    assert value[2] > value[1]
    assert choose_band(0, value, score, allowed, 2.0, in_phase=True).band == 1


def test_a_gain_under_the_hysteresis_keeps_the_band():
    # band 1's own SINR is 0.5 dB better than band 0's: under the 1 dB switching margin
    signal = 1e-10
    i0 = 1e-11
    received = [NOISE + signal + i0 - NOISE, NOISE + (i0 / 10 ** 0.05 - NOISE) + 1e-3 * signal, 1.0]
    value, score, allowed = _values(received)
    assert value[1] - value[0] == pytest.approx(2.0 * 0.05 * math.log(10), rel=1e-9)
    assert choose_band(0, value, score, allowed, 2.0, in_phase=True).band == 0
