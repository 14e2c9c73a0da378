"""SINR over node pairs, worked by hand on three nodes; channel plan leakage; link form."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env.errors import ActionError
from swarm_env.radio import (
    ChannelParams,
    channel_leakage_matrix,
    interference_matrix_w,
    link_coupling_matrix,
    sinr_matrix,
)

# Nodes A = 0, B = 1, C = 2. gain[i, k] from transmitter i to receiver k.
GAIN = np.array(
    [
        [0.0, 1e-6, 1e-7],  # A → B, A → C
        [1e-6, 0.0, 2e-7],  # B → A, B → C
        [1e-8, 1e-8, 0.0],  # C → A, C → B
    ]
)
POWER_W = np.array([1e-2, 1e-3, 1e-2])
NOISE_W = 1e-12


def test_three_nodes_all_transmitting_one_channel() -> None:
    params = ChannelParams()
    on = np.ones(3, dtype=bool)
    sinr, interference = sinr_matrix(GAIN, POWER_W, on, np.zeros(3, dtype=int), NOISE_W, params)
    # A→B: signal 1e-6·1e-2 = 1e-8 W; only C interferes at B: 1e-8·1e-2 = 1e-10 W
    #      SINR = 1e-8 / (1e-12 + 1e-10) = 1e-8 / 1.01e-10 = 99.0099
    assert interference[0, 1] == pytest.approx(1e-10, rel=1e-12)
    assert sinr[0, 1] == pytest.approx(99.00990099, rel=1e-9)
    # C→B: signal 1e-10; A interferes at B with 1e-8: 1e-10 / (1e-12 + 1e-8) = 9.99900e-3
    assert sinr[2, 1] == pytest.approx(1e-10 / (1e-12 + 1e-8), rel=1e-9)
    # A→C: signal 1e-7·1e-2 = 1e-9; B interferes at C with 2e-7·1e-3 = 2e-10: 1e-9/2.01e-10 = 4.97512
    assert sinr[0, 2] == pytest.approx(4.975124378, rel=1e-9)
    # B→A: signal 1e-9; C interferes at A with 1e-8·1e-2 = 1e-10: 1e-9 / 1.01e-10 = 9.90099
    assert sinr[1, 0] == pytest.approx(9.900990099, rel=1e-9)
    assert np.all(np.diagonal(sinr) == 0.0)
    assert np.all(np.diagonal(interference) == 0.0)


def test_silent_node_does_not_interfere_unless_all_mode() -> None:
    chan = np.zeros(3, dtype=int)
    b_silent = np.array([True, False, True])
    sinr, _ = sinr_matrix(GAIN, POWER_W, b_silent, chan, NOISE_W, ChannelParams(interferers="active"))
    # A→C with B silent: 1e-9 / 1e-12 = 1000
    assert sinr[0, 2] == pytest.approx(1000.0, rel=1e-9)
    # the link B→A is still defined (what it would see): 1e-9 / (1e-12 + 1e-10)
    assert sinr[1, 0] == pytest.approx(9.900990099, rel=1e-9)
    sinr_all, _ = sinr_matrix(GAIN, POWER_W, b_silent, chan, NOISE_W, ChannelParams(interferers="all"))
    assert sinr_all[0, 2] == pytest.approx(4.975124378, rel=1e-9)


def test_adjacent_channel_leaks_and_far_channels_are_orthogonal() -> None:
    on = np.ones(3, dtype=bool)
    params = ChannelParams(num_channels=3, adjacent_channel_leakage=1e-3)
    # A and B on channel 0, C on channel 1 (adjacent to A's): at B, C leaks 1e-3·1e-10 = 1e-13 W
    sinr, interference = sinr_matrix(GAIN, POWER_W, on, np.array([0, 0, 1]), NOISE_W, params)
    assert interference[0, 1] == pytest.approx(1e-13, rel=1e-9)
    # A→B: 1e-8 / (1e-12 + 1e-13) = 9090.909
    assert sinr[0, 1] == pytest.approx(9090.909090909, rel=1e-9)
    # C→A (channel 1): B (channel 0, adjacent) leaks 1e-3·(1e-6·1e-3) = 1e-12 at A
    #   signal 1e-8·1e-2 = 1e-10: SINR = 1e-10 / (1e-12 + 1e-12) = 50
    assert sinr[2, 0] == pytest.approx(50.0, rel=1e-9)
    # C on channel 2, two away from A's: no leakage, A→B sees noise only: 1e-8/1e-12 = 1e4
    sinr2, _ = sinr_matrix(GAIN, POWER_W, on, np.array([0, 0, 2]), NOISE_W, params)
    assert sinr2[0, 1] == pytest.approx(1e4, rel=1e-9)


def test_leakage_matrix() -> None:
    zeta = channel_leakage_matrix(4, 1e-3)
    expected = np.array(
        [
            [1.0, 1e-3, 0.0, 0.0],
            [1e-3, 1.0, 1e-3, 0.0],
            [0.0, 1e-3, 1.0, 1e-3],
            [0.0, 0.0, 1e-3, 1.0],
        ]
    )
    np.testing.assert_array_equal(zeta, expected)


def test_own_signal_cancels_exactly_when_it_dominates() -> None:
    # the link's own transmitter is 1e12 times stronger than the other interferer at the receiver
    gain = np.array([[0.0, 1e-3, 0.0], [0.0, 0.0, 0.0], [0.0, 1e-15, 0.0]])
    power = np.array([1.0, 1.0, 1.0])
    interference = interference_matrix_w(gain, power, np.ones(3, bool), np.zeros(3, int), ChannelParams())
    assert interference[0, 1] == pytest.approx(1e-15, rel=1e-3)


def test_link_form_matches_hand_values() -> None:
    params = ChannelParams(num_channels=2, adjacent_channel_leakage=1e-3)
    # links A→B (channel 0) and C→B... share a receiver; use A→B (ch 0) and B→C (ch 1)
    direct, coupling = link_coupling_matrix(GAIN, [0, 1], [1, 2], [0, 1], params)
    np.testing.assert_allclose(direct, [1e-6, 2e-7])
    # F[l, m] = ζ(c_m, c_l)·G[tx_m, rx_l], zero when tx_m is tx_l or rx_l:
    #   link 0 (A→B): link 1's transmitter B is its receiver -> 0
    #   link 1 (B→C): link 0's transmitter A on the adjacent channel: 1e-3·G[A, C] = 1e-10
    np.testing.assert_allclose(coupling, [[0.0, 0.0], [1e-10, 0.0]], atol=1e-30)
    # SINR of link 1 with p = (1e-2, 1e-3): 2e-10 / (1e-12 + 1e-10·1e-2) = 2e-10/2e-12 = 100
    p = np.array([1e-2, 1e-3])
    assert direct[1] * p[1] / (NOISE_W + coupling[1] @ p) == pytest.approx(100.0, rel=1e-9)


def test_bad_inputs_name_the_field() -> None:
    params = ChannelParams(num_channels=2)
    on = np.ones(3, dtype=bool)
    with pytest.raises(ActionError, match=r"channel\[1\]"):
        sinr_matrix(GAIN, POWER_W, on, np.array([0, 2, 0]), NOISE_W, params)
    with pytest.raises(ActionError, match=r"tx_power_w\[2\]"):
        sinr_matrix(GAIN, np.array([1.0, 1.0, -1.0]), on, np.zeros(3, int), NOISE_W, params)
    with pytest.raises(ActionError, match="channel"):
        sinr_matrix(GAIN, POWER_W, on, np.zeros(3), NOISE_W, params)
    with pytest.raises(ValueError, match="zero diagonal"):
        sinr_matrix(np.eye(3), POWER_W, on, np.zeros(3, int), NOISE_W, params)
