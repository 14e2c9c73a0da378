"""The paper's FDM MAC in the world: who is on the air, and the goodput every route link gets, against
eq. (1) computed by hand from the snapshot's gains and powers."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import swarm_env
from swarm_env.radio.gmsk import gmsk_goodput_bps
from swarm_env.radio.params import ChannelParams


def _fdm(name: str, **channel) -> swarm_env.Scenario:
    base = swarm_env.scenarios.get(name)
    return base.with_changes(channel=ChannelParams(**{**base.channel.to_dict(), "mac": "fdm", **channel}))


@pytest.mark.parametrize(("name", "channels"), [("toy", 1), ("s3", 3)])
def test_fdm_route_links_get_eq1_goodput_with_every_co_band_radio_on_the_air(name, channels):
    sc = _fdm(name, num_channels=channels, adjacent_channel_leakage=1e-3)
    env = swarm_env.parallel_env(sc, physics="kinematic", max_periods=6)
    env.reset(seed=3)
    for _ in range(4):
        env.step({a: env.keep_action(a) for a in env.agents})
    snap = env.snapshot()
    transmitters = sorted({i for p in snap.paths if p for i in p[:-1]})
    expected_on = np.zeros(sc.num_nodes)
    expected_on[transmitters] = 1.0
    assert snap.on_air.tolist() == expected_on.tolist()
    leak = {0: 1.0, 1: 1e-3}
    for path in snap.paths:
        for i, k in itertools.pairwise(path):
            interference = sum(
                leak.get(abs(int(snap.channel[j]) - int(snap.channel[i])), 0.0) * snap.gain[j, k] * snap.tx_power_w[j]
                for j in transmitters if j not in (i, k)
            )
            sinr = snap.gain[i, k] * snap.tx_power_w[i] / (snap.noise_w + interference)
            # rel 1e-6: a link at the GMSK cliff (0.15 bit/s of 250 kbit/s) amplifies rounding in the
            # interference sum ~70-fold; a missing or extra interferer moves it by orders of magnitude
            assert snap.goodput_bps[i, k] == pytest.approx(float(gmsk_goodput_bps(np.array(sinr), sc.channel)),
                                                           rel=1e-6, abs=1e-9)
    env.close()


def test_fdm_never_gives_two_in_links_of_one_receiver_one_band():
    sc = _fdm("s3")
    env = swarm_env.parallel_env(sc, physics="kinematic", max_periods=4)
    env.reset(seed=0)
    r1, r2 = sc.index_of("R1"), sc.index_of("R2")
    actions = {a: env.keep_action(a) for a in env.agents}
    # both sources into R1 (the old hop-index plan put both on band 0)
    for src in ("S1", "S2"):
        hops = np.array(actions[src]["next_hop"]).copy()
        hops[:] = r1
        actions[src]["next_hop"] = hops
    env.step(actions)
    snap = env.snapshot()
    assert snap.paths[0][1] == r1 and snap.paths[1][1] == r1
    assert snap.channel[sc.index_of("S1")] != snap.channel[sc.index_of("S2")]
    assert r2 not in snap.paths[1]
    env.close()


def test_min_hop_routes_on_the_fdm_toy_keep_two_hop_reuse_off_the_band_and_deliver():
    """FDM at full power on the min-hop routes (both sources through C, the lower index): the plan
    moves B off A's band (two in-links of one receiver) and off C's own band — on C's band B would
    hit E with C→E at SIR = 20·log10(d_BE/d_CE) ≈ 6 dB, far under GMSK's 10.7 dB (the earlier plan did
    that and nothing reached E). With three bands C→E has no co-band interferer, only the adjacent
    bands' 1e-3 leakage, so every route link decodes and both sessions deliver their source rates;
    the true-world reference, stepped in this env, also carries both."""
    from decomposition.reference.true_world import true_world_reference

    env = swarm_env.parallel_env("toy_fdm", physics="kinematic", max_periods=20)
    env.reset(seed=0)
    for _ in range(10):
        env.step({a: env.keep_action(a) for a in env.agents})
    snap = env.snapshot()
    a, b, c, e = 0, 1, 2, 4
    assert [p[1] for p in snap.paths] == [c, c]
    assert len({int(snap.channel[a]), int(snap.channel[b]), int(snap.channel[c])}) == 3
    assert 20 * np.log10(np.hypot(12.0, 3.0) / np.hypot(6.0, 1.5)) < 10.7  # what the old plan did to C→E
    interference = sum(1e-3 * snap.gain[j, e] * snap.tx_power_w[j] for j in (a, b)
                       if abs(int(snap.channel[j]) - int(snap.channel[c])) == 1)
    sinr = snap.gain[c, e] * snap.tx_power_w[c] / (snap.noise_w + interference)
    assert snap.sinr[c, e] == pytest.approx(sinr, rel=1e-6) and 10 * np.log10(sinr) > 12.0
    # delivered within 5 % of what the sources offer (whole 1024-byte packets per period)
    assert np.all(snap.session_throughput_bps >= 0.95 * snap.source_rate_bps)
    ref = true_world_reference(env.scenario, 0)
    assert min(ref.throughput_bps) > 50e3
    env.close()


def test_the_control_range_delivers_messages_below_the_radio_range():
    """s3_fdm: S2 reaches R3 at a full-power SNR between 0 and 12 dB (by hand from the path loss), so
    R3 hears S2's messages with a 0 dB control range (the FDM world's default) and not with a control
    range at the 12 dB radio range (random access's default)."""
    import math

    from swarm_env.radio.noise import noise_w

    sc = swarm_env.scenarios.get("s3_fdm")
    s2, r3 = sc.index_of("S2"), sc.index_of("R3")
    ch = sc.channel
    d = math.dist(sc.nodes[s2].position_m, sc.nodes[r3].position_m)
    loss = 20 * math.log10(4 * math.pi * ch.carrier_hz / 299_792_458.0) + 10 * ch.path_loss_exponent * math.log10(d)
    snr_db = 10.0 - loss - ch.extra_attenuation_db - 10 * math.log10(noise_w(ch) * 1e3)
    assert 3.0 < snr_db < 12.0 - 2.0  # well inside the gap, whatever the 1 dB shadowing draws
    heard = {}
    for level in (12.0, None, 0.0):
        env = swarm_env.parallel_env(sc, physics="kinematic", max_periods=4, message_size=4,
                                     control_range_snr_db=level)
        env.reset(seed=0)
        actions = {a: env.keep_action(a) for a in env.agents}
        actions["S2"]["message"] = np.full(4, 0.5, dtype=np.float32)
        obs = env.step(actions)[0]
        slots = list(obs["R3"]["L3_network"]["neighbor_id"])
        heard[level] = bool(obs["R3"]["messages"]["valid"][slots.index(s2)])
        env.close()
    assert heard == {12.0: False, None: True, 0.0: True}
    from swarm_env.errors import SwarmEnvError

    with pytest.raises(SwarmEnvError, match="control_range_snr_db: got nan"):
        swarm_env.parallel_env(sc, physics="kinematic", control_range_snr_db=float("nan"))
