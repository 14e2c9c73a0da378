"""Collision-averaged goodput of links that carry traffic, against hand cases and Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env.radio.collisions import expected_link_goodput_bps, strongest_columns
from swarm_env.radio.gmsk import gmsk_goodput_bps
from swarm_env.radio.params import ChannelParams

PARAMS = ChannelParams()
RAW = PARAMS.raw_bit_rate_bps
NOISE = 1e-14


def _gain(n: int, pairs: dict[tuple[int, int], float]) -> np.ndarray:
    g = np.zeros((n, n))
    for (i, k), v in pairs.items():
        g[i, k] = v
    return g


def test_a_strong_interferer_on_30_percent_of_the_time_costs_30_percent_of_the_packets():
    # link 0 -> 1 at SNR 30 dB; node 2 puts as much power on node 1 as the signal, so the link dies while 2 is on
    g = _gain(3, {(0, 1): 1e3 * NOISE / 1e-3, (2, 1): 1e3 * NOISE / 1e-3})
    power = np.array([1e-3, 0.0, 1e-3])
    out = expected_link_goodput_bps(g, power, np.array([1.0, 0.0, 0.3]), np.zeros(3, int), np.array([[0, 1]]),
                                    NOISE, PARAMS)
    # off (70 %): SNR 30 dB -> full rate; on (30 %): SINR ~0 dB -> nothing
    assert out[0] == pytest.approx(0.7 * RAW, rel=1e-9)


def test_interferers_on_other_channels_do_not_hit_the_link():
    params = ChannelParams(num_channels=3, adjacent_channel_leakage=1e-3)
    g = _gain(3, {(0, 1): 1e3 * NOISE / 1e-3, (2, 1): 1e3 * NOISE / 1e-3})
    power = np.array([1e-3, 0.0, 1e-3])
    out = expected_link_goodput_bps(g, power, np.array([1.0, 0.0, 1.0]), np.array([0, 0, 2]), np.array([[0, 1]]),
                                    NOISE, params)
    assert out[0] == pytest.approx(RAW)


def test_enumeration_matches_monte_carlo_over_on_off_states():
    rng = np.random.default_rng(3)
    n = 7
    # interferers from 10 dB below to 10 dB above the threshold-crossing level, links at 20-25 dB SNR
    g = 10.0 ** rng.uniform(-13.0, -10.5, (n, n))
    np.fill_diagonal(g, 0.0)
    links = np.array([[0, 1], [2, 3], [4, 5]])
    g[links[:, 0], links[:, 1]] = 10.0 ** rng.uniform(-10.0, -9.5, 3)
    power = np.full(n, 1e-3)
    act = rng.uniform(0.1, 0.9, n)
    noise = 1e-14
    exact = expected_link_goodput_bps(g, power, act, np.zeros(n, int), links, noise, PARAMS)
    samples = 40_000
    on = rng.random((samples, n)) < act
    mc = []
    for i, k in links:
        others = [j for j in range(n) if j not in (i, k)]
        interference = (on[:, others] * (g[others, k] * power[others])).sum(axis=1)
        mc.append(gmsk_goodput_bps(g[i, k] * power[i] / (noise + interference), PARAMS).mean())
    assert np.all(np.abs(exact - np.array(mc)) < 0.01 * RAW)
    assert np.ptp(exact) > 0.05 * RAW  # the links differ, so the comparison means something


def test_with_nothing_enumerated_it_is_goodput_at_the_mean_interference():
    rng = np.random.default_rng(5)
    n = 5
    g = rng.uniform(0.2, 1.0, (n, n)) * 1e-9
    np.fill_diagonal(g, 0.0)
    power = np.full(n, 1e-3)
    act = rng.uniform(0.0, 1.0, n)
    noise = 1e-12
    out = expected_link_goodput_bps(g, power, act, np.zeros(n, int), np.array([[0, 1]]), noise, PARAMS,
                                    max_enumerated=0)
    mean_i = sum(act[j] * g[j, 1] * power[j] for j in (2, 3, 4))
    assert out[0] == pytest.approx(float(gmsk_goodput_bps(np.array(g[0, 1] * power[0] / (noise + mean_i)), PARAMS)))


@pytest.mark.parametrize("seed", range(8))
def test_strongest_columns_equal_argsort(seed):
    # wide rows (the fast path), with exact ties, mostly-zero rows and rows with fewer than m values
    rng = np.random.default_rng(seed)
    for case in range(6):
        rows, cols, m = int(rng.integers(1, 60)), int(rng.integers(100, 700)), int(rng.integers(0, 9))
        values = rng.random((rows, cols)) * 10.0 ** rng.uniform(-18.0, 0.0, (rows, cols))
        if case == 1:
            values[rng.random((rows, cols)) < 0.98] = 0.0
        elif case == 2:
            values = np.round(values * 3) / 3
        elif case == 3:
            values[:, rng.integers(0, cols, 4)] = values.max()
        elif case == 4:
            values[rng.random((rows, cols)) < 0.995] = 0.0
            values[0] = 0.0
        np.testing.assert_array_equal(strongest_columns(values, m), np.argsort(-values, axis=1)[:, :m])


def _reference_expected_goodput(gain, power, activity, channel, links, noise_w, params, m_max=6):
    """The expectation written plainly: full interference terms, argsort, np.prod over the states."""
    from swarm_env.radio.sinr import channel_leakage_matrix

    tx, rx = links[:, 0], links[:, 1]
    zeta = channel_leakage_matrix(params.num_channels, params.adjacent_channel_leakage)
    g = np.asarray(gain, dtype=np.float64)
    terms = zeta[channel[None, :], channel[tx][:, None]] * g[:, rx].T * power[None, :]
    rows = np.arange(len(links))
    terms[rows, tx] = 0.0
    terms[rows, rx] = 0.0
    act = np.clip(activity, 0.0, 1.0)
    m = 0 if np.all((act == 0) | (act == 1)) else min(m_max, terms.shape[1] - 2)
    weighted = terms * act[None, :]
    order = np.argsort(-weighted, axis=1)[:, :m]
    top_power, top_act = terms[rows[:, None], order], act[order]
    rest = weighted.sum(axis=1) - weighted[rows[:, None], order].sum(axis=1)
    states = ((np.arange(2**m)[:, None] >> np.arange(m)[None, :]) & 1).astype(np.float64)
    interference = noise_w + rest[:, None] + top_power @ states.T
    prob = np.prod(np.where(states[None, :, :] > 0, top_act[:, None, :], 1.0 - top_act[:, None, :]), axis=2)
    signal = g[tx, rx] * power[tx]
    return np.sum(prob * gmsk_goodput_bps(signal[:, None] / interference, params), axis=1)


@pytest.mark.parametrize("seed", range(4))
def test_expected_goodput_equals_the_plain_expectation_bit_for_bit(seed):
    # 150 nodes (wide rows: the fast strongest-interferer search), float32 gains as the radio model
    # gives them, some radios on or off all period, some silent, three channels
    rng = np.random.default_rng(seed)
    n = 150
    pos = rng.uniform(0.0, 120.0, (n, 2))
    d = np.linalg.norm(pos[:, None] - pos[None, :], axis=2) + np.eye(n)
    gain = (1e-4 / d**2 * rng.uniform(0.5, 2.0, (n, n))).astype(np.float32)
    np.fill_diagonal(gain, 0.0)
    power = rng.uniform(1e-5, 1e-2, n)
    activity = rng.choice([0.0, 1.0, 0.3, 0.05, 0.9], n) * (rng.random(n) < [0.9, 0.3, 0.6, 0.1][seed])
    activity[rng.random(n) < 0.1] = rng.random()  # a few shared values: exact ties
    channel = rng.integers(0, 3, n)
    links = np.array([(i, (i + 1 + int(rng.integers(0, n - 1))) % n) for i in range(0, n, 2)], dtype=np.int64)
    params = ChannelParams(num_channels=3)
    got = expected_link_goodput_bps(gain, power, activity, channel, links, 1e-13, params)
    want = _reference_expected_goodput(gain, power, activity, channel, links, 1e-13, params)
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("cols", [1, 7, 8, 9, 127, 128, 129, 500, 1000, 1031, 4096])
def test_compiled_row_sums_equal_numpy_bit_for_bit(cols):
    """The expected goodput's rest-of-interference sum runs compiled; it must be numpy's own row sum
    (pairwise), or the random-access world would drift from its earlier trajectories."""
    from swarm_env.radio.collisions import _weighted_rows

    rng = np.random.default_rng(cols)
    terms = rng.random((40, cols)) * 10.0 ** rng.uniform(-14, 2, (40, cols))
    act = rng.random((40, cols))
    _, _, total = _weighted_rows(terms, act, np.arange(40), 0)
    np.testing.assert_array_equal(total, (terms * act).sum(axis=1))
