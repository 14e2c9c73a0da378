"""Random access: a backlogged radio whose own link delivers nothing keeps attempting (issue 17).

A radio cannot tell a dead link from a busy one; it only misses the acknowledgements. So it keeps
transmitting at least at its back-off floor, and while it is on the air it collides with the links
it interferes with. Before the fix it fell silent (airtime 0) and the other session captured the
band for free.

Geometry, worked by hand (n = 2, PL0 = 20·log10(4π·2.4 GHz/c) = 40.05 dB, A_att = 40 dB, 10 dBm,
N = −174 + 10·log10(500 kHz) + 8 = −109 dBm, so SNR(d) = 38.95 − 20·log10(d) dB; GMSK goodput is
exactly 0 below 0.66 dB and exactly R_b = 250 kbit/s above 17.98 dB, `swarm_env.radio.gmsk`):

* A → B, 10 m: SNR 18.95 dB, 250 kbit/s alone. C sits 8 m from B: while C is on the air the SIR
  at B is 20·log10(8/10) = −1.9 dB, so A → B delivers nothing then.
* "captured": C → D, 10.4 m (SNR 18.6 dB, in radio range, 250 kbit/s alone), but D is 5 m from A:
  while A is on the air the SIR at D is 20·log10(5/10.4) = −6.4 dB. A, offered 250 kbit/s, is on the
  air all period, so C → D delivers nothing (the s3 case of the known fault, 250k/1k).
* "out of reach": D is 92 m from C (SNR −0.3 dB), C → D delivers nothing even alone; the route
  C → D is set by hand (min-hop routing finds none).

In the steady state C, with its backlog, is on the air at the floor (its attempts all fail, so
backoff halves it there), A at 1, and A → B delivers (1 − a_C)·R_b.
"""

from __future__ import annotations

import numpy as np
import pytest

import swarm_env
from swarm_env.network.mac import BACKOFF_FLOOR
from swarm_env.radio.gmsk import gmsk_goodput_bps
from swarm_env.radio.params import ChannelParams
from swarm_env.scenario import Bounds, Node, Scenario, Session

A, B, C, D = 0, 1, 2, 3
D_POSITION = {"captured": (0.0, 5.0, 2.0), "out_of_reach": (10.0, 100.0, 2.0)}


def _scenario(case: str) -> Scenario:
    nodes = (
        Node("A", "source", (0.0, 0.0, 2.0), hold=True),
        Node("B", "destination", (10.0, 0.0, 2.0), hold=True),
        Node("C", "source", (10.0, 8.0, 2.0), hold=True),
        Node("D", "destination", D_POSITION[case], hold=True),
    )
    return Scenario(
        name=f"ra_loser_{case}", nodes=nodes,
        sessions=(Session("strong", "A", "B"), Session("loser", "C", "D")),
        bounds=Bounds((-5.0, -5.0, 0.0), (20.0, 110.0, 5.0)),
        channel=ChannelParams(path_loss_exponent=2.0, extra_attenuation_db=40.0, mac="random_access"),
    )


@pytest.mark.parametrize("case", ["captured", "out_of_reach"])
def test_a_backlogged_radio_on_a_dead_link_keeps_attempting_and_colliding(case):
    sc = _scenario(case)
    env = swarm_env.parallel_env(sc, physics="kinematic", max_periods=40)
    env.reset(seed=0)
    rb = sc.channel.raw_bit_rate_bps
    history = []
    for _ in range(30):
        actions = {a: env.keep_action(a) for a in env.agents}
        actions["A"]["set_rate"][0] = 1
        actions["A"]["source_rate_bps"][0] = 250e3
        actions["C"]["set_rate"][1] = 1
        actions["C"]["source_rate_bps"][1] = 1e3
        if case == "out_of_reach":
            actions["C"]["next_hop"][1] = D
        env.step(actions)
        history.append(env.snapshot())
    env.close()
    snap = history[-1]
    assert snap.paths == ((A, B), (C, D))
    gain, power, noise = snap.gain, snap.tx_power_w, snap.noise_w
    # the hand-worked figures: A -> B alone at R_b, dead while C is on; C -> D dead (A on, or alone)
    alone_ab = float(gmsk_goodput_bps(np.array(gain[A, B] * power[A] / noise), sc.channel))
    hit_ab = float(gmsk_goodput_bps(np.array(gain[A, B] * power[A] / (noise + gain[C, B] * power[C])), sc.channel))
    assert (alone_ab, hit_ab) == (rb, 0.0)
    cd_alone = float(gmsk_goodput_bps(np.array(gain[C, D] * power[C] / noise), sc.channel))
    cd_with_a = float(gmsk_goodput_bps(np.array(gain[C, D] * power[C] / (noise + gain[A, D] * power[A])), sc.channel))
    assert cd_with_a == 0.0 and cd_alone == (rb if case == "captured" else 0.0)

    # every radio starts on the air, so period 0 is a full collision and backoff halves A's cap; once it
    # has climbed back (+0.1 a period) C's link is dead. From then on the loser keeps its backlog
    # (nothing of it arrives) and attempts at least at the floor
    for s in history[7:]:
        assert s.queues_bits[1, C] > 0 and s.session_throughput_bps[1] == 0.0
        assert s.on_air[C] >= BACKOFF_FLOOR
    assert history[-1].queues_bits[1, C] > history[10].queues_bits[1, C]
    # steady state: every attempt failed, so backoff holds it at the floor; A is on all period
    assert snap.on_air[C] == pytest.approx(BACKOFF_FLOOR, abs=1e-12)
    assert snap.on_air[A] == pytest.approx(1.0, abs=1e-12)
    # A -> B: the expectation over C's on/off state, by hand, strictly below the alone value
    expected_ab = (1.0 - snap.on_air[C]) * alone_ab + snap.on_air[C] * hit_ab
    assert snap.goodput_bps[A, B] == pytest.approx(expected_ab, rel=1e-9)
    assert snap.goodput_bps[A, B] < alone_ab
    assert snap.session_throughput_bps[0] == pytest.approx((1.0 - BACKOFF_FLOOR) * rb, rel=1e-9)
    assert _assert_backs_off(history) >= 15  # C, from period 12 on


def test_a_backlog_left_off_the_routes_is_attempted_and_measured_like_any_other():
    """s3 at 100 kbit/s each: from period 8 R1 forwards session 1 to R4, leaving R3's backlog off the
    working paths. R3 still forwards it (its next hop still leads to D1), so under random access it is
    on the air for it; its link's goodput is the expectation over who is on the air and the MAC
    measures it, so R3 drains the backlog and falls silent. (Measured only on the routes, R3 → D1 was
    dead at the all-on SINR: R3 attempted at cap 1 for ever, none of it measured, and its jamming cut
    both sessions to 0.)"""
    env = swarm_env.parallel_env("s3", physics="kinematic", max_periods=30)
    env.reset(seed=0)
    sc = env.scenario
    r1, r3, r4 = sc.index_of("R1"), sc.index_of("R3"), sc.index_of("R4")
    history = []
    for t in range(20):
        actions = {a: env.keep_action(a) for a in env.agents}
        for s, src in enumerate(("S1", "S2")):
            actions[src]["set_rate"][s] = 1
            actions[src]["source_rate_bps"][s] = 100e3
        if t >= 8:
            actions["R1"]["next_hop"][0] = r4
        env.step(actions)
        history.append(env.snapshot())
    env.close()
    before, moved = history[7], history[8]
    assert r3 in before.paths[0] and r3 not in moved.paths[0] and moved.paths[0][1:3] == (r1, r4)
    stranded = before.queues_bits[0, r3]
    assert stranded > 0
    # the whole backlog goes to D1 in the period the route moves, and R3 is silent afterwards
    dt = sc.control_period_s
    assert moved.forwarded_bps[0, r3] * dt == pytest.approx(stranded, rel=1e-9)
    assert moved.queues_bits[0, r3] == 0.0 and moved.on_air[r3] > 0
    assert all(s.on_air[r3] == 0.0 and s.queues_bits[:, r3].sum() == 0.0 for s in history[9:])
    assert all(min(s.session_throughput_bps) > 10e3 for s in history[9:])


def test_a_radio_that_gets_nothing_through_backs_off_to_the_floor():
    """The same rule on every radio of s3 driven by SwarmControl (seed 0, 60 periods: routes move,
    backlogs are left behind, links die). Before a backlog left off the routes was measured, R3 sat on
    the air at cap 1 from period 8 on with nothing sent, and the network delivered nothing."""
    import controllers

    env = swarm_env.parallel_env("s3", physics="kinematic", max_periods=60, message_size=34)
    trace = controllers.run_episode(env, controllers.make_policies("swarmcontrol", env, scenario=env.scenario),
                                    seed=0)
    _assert_backs_off(trace.snapshots)
    assert np.all(trace.throughput_bps()[-20:].sum(axis=1) > 0)  # the network does not die


def _assert_backs_off(snapshots) -> int:
    """Backoff (swarm_env.network.mac): a radio on the air whose packets all fail halves its cap each
    period, never below the floor; from a cap ≤ 1, five such periods in a row leave it at
    max(0.05, 1/32) = 0.05. "All failed" is read from the data plane: on the air, nothing sent.
    Returns how many (period, radio) pairs it checked."""
    on_air = np.array([s.on_air for s in snapshots])
    sent = np.array([s.forwarded_bps.sum(axis=0) for s in snapshots])
    failed_all = (on_air > 0) & (sent == 0)
    checked = 0
    for t in range(5, len(snapshots)):
        for i in np.flatnonzero(failed_all[t - 5:t].all(axis=0)):
            assert on_air[t, i] <= BACKOFF_FLOOR + 1e-12, (t, i)
            checked += 1
    return checked
