"""The true-world reference against hand-worked cases and against its own stepped verification."""

from __future__ import annotations

import math

import numpy as np
import pytest

import swarm_env
from decomposition.reference.true_world import true_world_reference
from swarm_env.network.rate_region import best_rates
from swarm_env.radio.gmsk import gmsk_goodput_bps
from swarm_env.radio.noise import noise_w
from swarm_env.radio.params import ChannelParams
from swarm_env.scenario import Bounds, Node, Scenario, Session

ATTENUATION_DB = 48.0


def _snr_by_hand(channel: ChannelParams, a, b, p_dbm: float = 10.0) -> float:
    d = math.dist(a, b)
    loss = 20 * math.log10(4 * math.pi * channel.carrier_hz / 299_792_458.0) + 20 * math.log10(d) + ATTENUATION_DB
    return 10 ** ((p_dbm - loss - 10 * math.log10(noise_w(channel) * 1e3)) / 10)


def _open_sky(nodes, sessions, channels: int) -> Scenario:
    channel = ChannelParams(path_loss_exponent=2.0, extra_attenuation_db=ATTENUATION_DB, num_channels=channels,
                            mac="fdm")
    return Scenario(name="hand", nodes=nodes, sessions=sessions,
                    bounds=Bounds((-5.0, -10.0, 0.0), (30.0, 10.0, 8.0), kind="open_sky"), channel=channel)


def test_a_relay_chain_carries_the_weaker_links_goodput():
    s, r, d = (0.0, 0.0, 3.0), (6.0, 0.0, 3.0), (14.8, 0.0, 3.0)  # R→D just inside radio range (12 dB)
    sc = _open_sky((Node("S", "source", s, hold=True), Node("R", "relay", r, hold=True),
                    Node("D", "destination", d, hold=True)), (Session("s", "S", "D"),), channels=2)
    # no co-channel interferer: each link decodes at its SNR (adjacent-band leakage is 1e-3 of one radio)
    g = [float(gmsk_goodput_bps(np.array(_snr_by_hand(sc.channel, a, b)), sc.channel)) for a, b in ((s, r), (r, d))]
    assert g[1] < g[0] - 500.0  # the second hop is the bottleneck, on the GMSK cliff's shoulder
    ref = true_world_reference(sc, 0)
    assert ref.configuration.paths == ((0, 1, 2),)
    # stepped, not solved: the radio runs at exactly full load, which the fluid data plane reaches to ~1e-4
    assert ref.throughput_bps[0] == pytest.approx(g[1], rel=1e-3)
    assert ref.log_rate_utility == pytest.approx(math.log(g[1] / 1e3), abs=1e-3)


def test_two_sessions_through_one_relay_radio_split_its_airtime_evenly():
    nodes = (Node("S1", "source", (0.0, -2.0, 3.0), hold=True), Node("S2", "source", (0.0, 2.0, 3.0), hold=True),
             Node("R", "relay", (5.0, 0.0, 3.0), hold=True), Node("D", "destination", (10.0, 0.0, 3.0), hold=True))
    sessions = (Session("a", "S1", "D"), Session("b", "S2", "D"))
    sc = _open_sky(nodes, sessions, channels=3)
    g_rd = float(gmsk_goodput_bps(np.array(_snr_by_hand(sc.channel, nodes[2].position_m, nodes[3].position_m)),
                                  sc.channel))
    ref = true_world_reference(sc, 0)
    band = ref.configuration.sub_band
    assert len({band[0], band[1], band[2]}) == 3  # no co-band radio on any route link
    assert ref.throughput_bps == pytest.approx((g_rd / 2, g_rd / 2), rel=2e-3)
    total = true_world_reference(sc, 0, objective="sum_rate")
    assert total.sum_throughput_bps == pytest.approx(g_rd, rel=2e-3)


def test_exact_rates_meet_the_kkt_conditions_of_one_shared_radio():
    paths = ((0, 2, 3), (1, 2, 3))
    goodput = {(0, 2): 200e3, (1, 2): 50e3, (2, 3): 240e3}
    lo, hi = np.array([1e3, 1e3]), np.array([250e3, 250e3])
    value, rates = best_rates(paths, goodput, lo, hi, "log_rate")
    # R's radio: (r1 + r2)/240k <= 1 binds at 120k each; S2's radio allows 50k, so r2 = 50k, r1 = 190k
    assert rates == pytest.approx([190e3, 50e3], rel=1e-4)
    assert value == pytest.approx(math.log(190) + math.log(50), abs=1e-4)


def test_the_search_prediction_is_what_stepping_the_env_measures():
    base = swarm_env.scenarios.get("s3")
    sc = base.with_changes(channel=ChannelParams(**{**base.channel.to_dict(), "mac": "fdm"}))
    ref = true_world_reference(sc, 1, verify_top=1)
    assert math.isfinite(ref.log_rate_utility)
    assert ref.log_rate_utility == pytest.approx(ref.predicted_utility, abs=0.01)


def test_bad_options_are_refused_by_name():
    with pytest.raises(ValueError, match="objective: got 'max'"):
        true_world_reference(swarm_env.scenarios.get("s3"), 0, objective="max")
    with pytest.raises(ValueError, match=r"channel\.mac: got 'random_access'"):
        base = swarm_env.scenarios.get("s3")
        true_world_reference(base.with_changes(channel=ChannelParams(**{**base.channel.to_dict(),
                                                                        "mac": "random_access"})), 0)


def test_with_motion_the_reference_flies_the_relays_and_beats_holding_on_s6_fdm():
    """s6_fdm's relays start in an interfering row where no route pair carries both sessions
    (calibration: motion); letting them fly first, the reference finds a layout that does."""
    from decomposition.reference.true_world import step_configuration

    sc = swarm_env.scenarios.get("s6_fdm")
    hold = true_world_reference(sc, 0, verify_top=1)
    moved = true_world_reference(sc, 0, motion=True, layouts=12, verify_top=2)
    assert not math.isfinite(hold.log_rate_utility)
    assert math.isfinite(moved.log_rate_utility) and min(moved.throughput_bps) > 10e3
    assert moved.configuration.positions_m is not None
    # the stepped figure is reproducible from the configuration alone
    again = step_configuration(sc, moved.configuration, 0)
    assert tuple(again) == pytest.approx(moved.throughput_bps, rel=1e-9)
