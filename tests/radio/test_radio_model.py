"""RadioModel end to end: a three-node case by hand, caching, threads, the benchmark."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env.radio import ChannelParams, RadioModel, fit_gap
from swarm_env.radio.benchmark import time_radio_update

NO_BOXES = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
G0 = 10 ** (-40.052008 / 10)  # free-space gain at 1 m, 2.4 GHz: 9.8810e-5
NOISE_W = 1.2559e-14  # −109.01 dBm


def test_three_nodes_by_hand() -> None:
    # A (0,0,0), B (10,0,0), C (0,20,0); n = 2: G_AB = G0/100, G_AC = G0/400, G_BC = G0/500
    positions = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 20.0, 0.0]])
    power = np.full(3, 1e-3)  # 0 dBm each
    with RadioModel(ChannelParams(), *NO_BOXES) as model:
        model.reset(3, np.random.default_rng(0))
        state = model.evaluate(positions, power, np.ones(3, bool), np.zeros(3, int))
        quiet_c = model.evaluate(positions, power, np.array([True, True, False]), np.zeros(3, int))
    assert state.noise_w == pytest.approx(NOISE_W, rel=1e-4)
    np.testing.assert_allclose(state.gain[0], [0.0, G0 / 100, G0 / 400], rtol=1e-6)
    np.testing.assert_allclose(state.gain[:, 2], [G0 / 400, G0 / 500, 0.0], rtol=1e-6)
    # A→B: S = 1e-3·G0/100 = 9.881e-10 W; C interferes at B with 1e-3·G0/500 = 1.9762e-10 W
    #   SINR = (1/100)/(1/500) / (1 + N/I) = 5 / (1 + 1.2559e-14/1.9762e-10) = 5/(1 + 6.355e-5) = 4.99968
    assert state.interference_w[0, 1] == pytest.approx(1e-3 * G0 / 500, rel=1e-6)
    assert state.sinr[0, 1] == pytest.approx(5 / (1 + NOISE_W / (1e-3 * G0 / 500)), rel=1e-5)
    # A→C: S ∝ 1/400, B interferes at C ∝ 1/500: SINR ≈ 1.25 (0.97 dB), far below the GMSK cliff
    assert state.sinr[0, 2] == pytest.approx(1.25 / (1 + NOISE_W / (1e-3 * G0 / 500)), rel=1e-5)
    assert state.goodput_bps[0, 2] < 1e-300  # (1 − Pb)^8192 with Pb = 0.085: e^−730
    # 7 dB (A→B) is at the cliff's foot: Pb = ½erfc(√(0.75·5.01)) = 3.1e-3, 1 − PER = e^−25.1
    assert 0.0 < state.goodput_bps[0, 1] < 1e-3
    # capacity with the fitted gap: W·log2(1 + SINR/Γ)
    gap = fit_gap(ChannelParams()).gap_linear
    assert state.capacity_bps[0, 1] == pytest.approx(250e3 * np.log2(1 + state.sinr[0, 1] / gap), rel=1e-6)
    # C silent: A→B sees noise only, S/N = 9.881e-10/1.2559e-14 = 78 676 (48.96 dB): full rate
    assert quiet_c.sinr[0, 1] == pytest.approx(1e-3 * G0 / 100 / NOISE_W, rel=1e-4)
    assert quiet_c.goodput_bps[0, 1] == 250e3
    assert quiet_c.capacity_bps[0, 1] == 250e3
    for matrix in (state.gain, state.interference_w, state.sinr, state.goodput_bps, state.capacity_bps):
        assert np.all(np.diagonal(matrix) == 0.0)
        assert not matrix.flags.writeable


def test_gain_is_cached_while_nodes_hold() -> None:
    positions = np.random.default_rng(1).uniform(0, 30, (8, 3))
    with RadioModel(ChannelParams(), *NO_BOXES) as model:
        model.reset(8, np.random.default_rng(0))
        first = model.gain(positions)
        assert model.gain(positions.copy()) is first
        moved = positions.copy()
        moved[3, 2] += 0.25
        assert model.gain(moved) is not first


def test_threaded_rows_equal_inline() -> None:
    rng = np.random.default_rng(4)
    n = 400  # above the threading threshold
    positions = rng.uniform(0, 100, (n, 3))
    power = 10 ** ((rng.uniform(-20, 10, n) - 30) / 10)
    transmitting = rng.random(n) < 0.7
    params = ChannelParams(num_channels=3, shadowing_sigma_db=4.0)
    channel = rng.integers(0, 3, n)
    states = []
    for threads in (1, 2, 3):
        with RadioModel(params, *NO_BOXES, num_threads=threads) as model:
            model.reset(n, np.random.default_rng(8))
            states.append(model.evaluate(positions, power, transmitting, channel))
    for other in states[1:]:
        np.testing.assert_array_equal(other.gain, states[0].gain)
        np.testing.assert_allclose(other.interference_w, states[0].interference_w, rtol=1e-12, atol=0)
        np.testing.assert_allclose(other.sinr, states[0].sinr, rtol=1e-12)
        np.testing.assert_allclose(other.goodput_bps, states[0].goodput_bps, rtol=1e-9)
        np.testing.assert_allclose(other.capacity_bps, states[0].capacity_bps, rtol=1e-6)


def test_benchmark_runs() -> None:
    assert time_radio_update(60, repeats=2) > 0.0
    assert time_radio_update(30, repeats=2, num_obstacles=3, moving=True) > 0.0
