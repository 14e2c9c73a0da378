"""The snapshot's radio and network numbers agree with independent recomputation from its own fields."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import swarm_env
from swarm_env.units import dbm_to_w


@pytest.fixture(scope="module")
def snapshots():
    env = swarm_env.parallel_env("s1", physics="kinematic", max_periods=30)
    env.reset(seed=4)
    out = []
    for _ in range(30):
        env.step({a: env.keep_action(a) for a in env.agents})
        out.append(env.snapshot())
    env.close()
    return out


def test_sinr_is_signal_over_noise_plus_cochannel_interference(snapshots):
    sc = swarm_env.scenarios.get("s1")
    for prev, snap in itertools.pairwise(snapshots):
        g, p, n = snap.gain.astype(float), snap.tx_power_w, len(snap.node_ids)
        on = prev.airtime > 0  # who transmitted in the period before this one
        chan = snap.channel
        for i in range(n):
            for k in range(n):
                if i == k:
                    continue
                interferers = [j for j in range(n) if j not in (i, k) and on[j]]
                leak = [1.0 if chan[j] == chan[i] else (sc.channel.adjacent_channel_leakage
                        if abs(chan[j] - chan[i]) == 1 else 0.0) for j in interferers]
                interference = sum(z * g[j, k] * p[j] for z, j in zip(leak, interferers, strict=True))
                expected = g[i, k] * p[i] / (snap.noise_w + interference)
                assert snap.sinr[i, k] == pytest.approx(expected, rel=1e-5)


def test_noise_is_thermal_plus_noise_figure_plus_background(snapshots):
    thermal_dbm = -174.0 + 10 * np.log10(500e3) + 8.0
    assert snapshots[0].noise_w == pytest.approx(dbm_to_w(thermal_dbm) + dbm_to_w(-95.0), rel=1e-9)


def test_delivered_rate_never_exceeds_offered_or_any_hop_of_the_route(snapshots):
    for snap in snapshots:
        for s, path in enumerate(snap.paths):
            thr = snap.session_throughput_bps[s]
            if path is None:
                continue
            bottleneck = min(snap.goodput_bps[a, b] for a, b in itertools.pairwise(path))
            assert thr <= bottleneck + 1e-6
            assert thr <= 250e3


def test_queues_stay_within_the_buffer_and_airtime_within_one(snapshots):
    buffer = swarm_env.scenarios.get("s1").network.buffer_bits
    for snap in snapshots:
        assert np.all(snap.queues_bits >= 0) and np.all(snap.queues_bits <= buffer + 1e-6)
        assert np.all(snap.airtime >= 0) and np.all(snap.airtime <= 1 + 1e-12)
