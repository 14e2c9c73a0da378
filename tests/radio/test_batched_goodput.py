"""The batched FDM route-link goodput equals, per world, the single world's rule: the radio's
goodput with failed nodes zeroed, and each route link at `expected_link_goodput_bps` with the 0/1
radios on the air (the independent reference)."""

from __future__ import annotations

import numpy as np
import pytest

import swarm_env
from swarm_env.batched import BatchedRadioModel, hop_indices_batched
from swarm_env.batched.goodput import fdm_link_goodput_batched, route_links_batched
from swarm_env.errors import SwarmEnvError
from swarm_env.network import min_hop_routes
from swarm_env.network.routing import trace_session_paths
from swarm_env.radio.collisions import expected_link_goodput_bps

B = 6


@pytest.mark.parametrize("name", ["s3_fdm", "s5_fdm", "s1_fdm"])
def test_fdm_route_goodput_equals_the_single_rule_per_world(name):
    sc = swarm_env.scenarios.get(name)
    n = sc.num_nodes
    src, dst = sc.session_endpoints()
    rng = np.random.default_rng(3)
    radio = BatchedRadioModel(sc.channel, *sc.obstacle_arrays(), num_worlds=B)
    radio.reset(n, [np.random.default_rng(k) for k in range(B)])
    pos = sc.initial_positions_m()[None] + rng.normal(0, 1.0, (B, n, 3))
    power = rng.uniform(0.01, 0.1, (B, n))
    on_air = (rng.random((B, n)) < 0.7).astype(float)
    channel = rng.integers(0, sc.channel.num_channels, (B, n))
    failed = rng.random((B, n)) < 0.1
    state = radio.evaluate(pos, power, on_air, channel)
    table = np.stack([min_hop_routes(~np.eye(n, dtype=bool) & (rng.random((n, n)) < 0.5), dst) for _ in range(B)])
    links = route_links_batched(table, hop_indices_batched(table, src, dst), dst)
    got = fdm_link_goodput_batched(state.goodput_bps, state.gain, power, on_air, channel, links, failed,
                                   radio.noise_w, sc.channel)
    checked = 0
    for k in range(B):
        ref = np.array(state.goodput_bps[k], dtype=float)
        ref[failed[k], :] = 0.0
        ref[:, failed[k]] = 0.0
        served = sorted({(p[h], p[h + 1]) for p in trace_session_paths(table[k], src, dst) if p
                         for h in range(len(p) - 1)})
        np.testing.assert_array_equal(links[links[:, 0] == k, 1:], np.array(served, dtype=np.int64).reshape(-1, 2))
        if served:
            arr = np.array(served)
            value = expected_link_goodput_bps(state.gain[k], power[k], on_air[k], channel[k], arr,
                                              radio.noise_w, sc.channel)
            value[failed[k][arr[:, 0]] | failed[k][arr[:, 1]]] = 0.0
            ref[arr[:, 0], arr[:, 1]] = value
            checked += len(served)
        np.testing.assert_array_equal(got[k], ref)
    assert checked > 0


def test_fractional_airtime_is_refused_by_name():
    sc = swarm_env.scenarios.get("s3_fdm")
    n = sc.num_nodes
    with pytest.raises(SwarmEnvError, match="on_air: got 'fractional airtimes'"):
        fdm_link_goodput_batched(np.zeros((1, n, n)), np.zeros((1, n, n), np.float32), np.ones((1, n)),
                                 np.full((1, n), 0.5), np.zeros((1, n), int), np.zeros((0, 3), int),
                                 np.zeros((1, n), bool), 1e-12, sc.channel)
