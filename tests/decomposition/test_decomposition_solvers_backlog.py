"""Backlog prices (``prices="backlog"``) of the log-rate node program, checked on hand-worked cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from decomposition.solvers.base import InLink, MessageLayout, NodeInputs, OutLink
from decomposition.solvers.log_rate import DEFAULT_SNR_FLOOR_DB, LogRateSolver
from swarm_env.radio.params import ChannelParams

LAYOUT = MessageLayout(num_sessions=1, num_channels=1)
CHANNEL = ChannelParams(num_channels=1)
B = 16384.0  # two 1024-byte packets


def _solver(**options) -> LogRateSolver:
    return LogRateSolver(LAYOUT, CHANNEL, optimizes_power=True, rate_sessions=(0,),
                         rate_limits_bps={0: (1e3, 250e3)}, prices="backlog", backlog_target_bits=B,
                         rate_smoothing=1.0, **options)


def _inputs(*, queue: float, sent: float, rate: float, downstream_price: float, power_w: float = 0.01,
            gain: float = 1e-9, noise_w: float = 1e-13) -> NodeInputs:
    """A source (node 0) whose session 0 goes 0 → 1; node 1's message announces ``downstream_price``."""
    msg = LAYOUT.empty()
    msg[LAYOUT.path_price] = downstream_price
    msg[LAYOUT.power] = 0.0
    return NodeInputs(index=0, step=0, tx_power_w=power_w, p_min_w=1e-5, p_max_w=0.01,
                      position_m=np.zeros(3), channel=0, noise_w=noise_w, received_power_w=np.array([noise_w]),
                      in_links=(), out_links=(OutLink(rx=1, gain=gain, sinr=100.0, load_bps=rate, sessions=(0,)),),
                      neighbor_gain={1: gain}, next_hop={0: 1}, source_rate_bps={0: rate},
                      inbox={1: msg}, queue_bits={0: queue}, forwarded_bps={0: sent})


def test_queueing_delay_is_the_price_and_the_rate_keeps_b_bits_queued():
    solver = _solver()
    # first period: 10 kbit queued while sending 100 kbit/s, delay 0.1 s; no earlier period to call it
    # steady, so no base delay yet: the whole delay is the price and r = B/0.1
    solution, msg = solver.step(_inputs(queue=10e3, sent=100e3, rate=100e3, downstream_price=0.0))
    assert msg[LAYOUT.out_price][0] == pytest.approx(0.1)
    assert solution.rates_bps[0] == pytest.approx(B / 0.1)
    # the same again: a steady period, so 0.1 s is the base delay of the bits in flight, no congestion
    solution, msg = solver.step(_inputs(queue=10e3, sent=100e3, rate=100e3, downstream_price=0.0))
    assert msg[LAYOUT.out_price][0] == pytest.approx(0.0)
    assert solution.rates_bps[0] == pytest.approx(125e3)  # q = 0: grow by 25 %
    # the queue builds to 60 kbit at the same service: delay 0.6 s, price 0.6 − 0.1 = 0.5 s
    solution, msg = solver.step(_inputs(queue=60e3, sent=100e3, rate=125e3, downstream_price=0.3))
    assert msg[LAYOUT.out_price][0] == pytest.approx(0.5)
    assert msg[LAYOUT.path_price][0] == pytest.approx(0.8)  # own 0.5 s + downstream 0.3 s
    assert solution.rates_bps[0] == pytest.approx(B / 0.8)  # r = B/q: B bits kept queued on the path


def test_a_draining_or_jumping_period_does_not_lower_the_base_delay():
    solver = _solver()
    for _ in range(2):  # steady at 0.25 s of bits in flight
        solver.step(_inputs(queue=25e3, sent=100e3, rate=100e3, downstream_price=0.0))
    # the inflow stopped: the queue drains to 1 kbit while sending 100 kbit/s (delay 0.01 s)
    _, msg = solver.step(_inputs(queue=1e3, sent=100e3, rate=100e3, downstream_price=0.0))
    assert msg[LAYOUT.out_price][0] == pytest.approx(0.0)  # below the base: no price, base kept
    # the service jumps (60 → 100 kbit/s would be +67 %): not steady either
    solver.step(_inputs(queue=6e3, sent=60e3, rate=100e3, downstream_price=0.0))
    _, msg = solver.step(_inputs(queue=5e3, sent=100e3, rate=100e3, downstream_price=0.0))
    # back to steady with 50 kbit queued at 100 kbit/s: 0.5 s, of which 0.25 s in flight
    _, msg = solver.step(_inputs(queue=50e3, sent=100e3, rate=100e3, downstream_price=0.0))
    assert msg[LAYOUT.out_price][0] == pytest.approx(0.25)


def test_a_dead_link_gets_a_prohibitive_price_and_the_rate_falls_to_its_minimum():
    solver = _solver()
    solution, msg = solver.step(_inputs(queue=200e3, sent=0.0, rate=50e3, downstream_price=0.0))
    assert msg[LAYOUT.out_price][0] == pytest.approx(200e3 / 1e3)  # Q / f_0 with f_0 = 1 kbit/s
    assert solution.rates_bps[0] == pytest.approx(1e3)


def test_the_receiver_prices_its_in_link_with_the_transmitters_published_delay():
    solver = LogRateSolver(LAYOUT, CHANNEL, optimizes_power=False, rate_sessions=(),
                           rate_limits_bps={}, prices="backlog")
    upstream = LAYOUT.empty()
    upstream[LAYOUT.out_price] = 0.25
    upstream[LAYOUT.power] = 0.01
    sinr, interference = 10.0, 2e-13  # below the capacity cap (SINR < Γ·(2^(R_b/W) − 1) ≈ 23)
    inputs = NodeInputs(index=1, step=0, tx_power_w=0.01, p_min_w=1e-5, p_max_w=0.01, position_m=np.zeros(3),
                        channel=0, noise_w=1e-13, received_power_w=np.array([1e-13]),
                        in_links=(InLink(tx=0, channel=0, gain=1e-9, sinr=sinr, interference_w=interference,
                                         load_bps=50e3, sessions=(0,)),),
                        out_links=(), neighbor_gain={0: 1e-9}, next_hop={}, source_rate_bps={},
                        destination_of=(0,), inbox={0: upstream})
    _, msg = solver.step(inputs)
    tx, _ch, lam, psi, m, tolerated, weight = LAYOUT.slots(msg)[0]
    assert (tx, lam) == (0.0, pytest.approx(0.25))
    # ψ = λ·SINR·dc/dSINR with dc/dSINR = W/(ln 2·(Γ + SINR)) below the cap, written out here
    from swarm_env.radio.capacity import fit_gap
    gap = fit_gap(CHANNEL).gap_linear
    expected_psi = 0.25 * sinr * CHANNEL.capacity_bandwidth_hz / (math.log(2.0) * (gap + sinr))
    assert psi == pytest.approx(expected_psi, rel=1e-6)
    assert m == pytest.approx(expected_psi / interference, rel=1e-6)
    # collision terms: S/γ_c − N with S = SINR·I and γ_c the 50 % PER SINR; w = λ·load/R_b
    from swarm_env.radio.gmsk import sinr_for_packet_error_rate
    kill = float(sinr_for_packet_error_rate(0.5, CHANNEL))
    assert tolerated == pytest.approx(sinr * interference / kill - 1e-13, rel=1e-6)
    assert weight == pytest.approx(0.25 * 50e3 / CHANNEL.raw_bit_rate_bps, rel=1e-6)
    assert msg[LAYOUT.path_price][0] == 0.0  # the destination announces 0


def test_power_never_drops_below_the_interference_free_snr_floor():
    solver = _solver()
    gain, noise = 1e-9, 1e-13
    floor_w = 10.0 ** (DEFAULT_SNR_FLOOR_DB / 10.0) * noise / gain  # ≈ 2.0e-3 W
    # heavy interference prices from a neighbor and no own congestion push the power down ...
    victim = LAYOUT.empty()
    victim[LAYOUT.slots_start:LAYOUT.slots_start + 7] = (2.0, 0.0, 1.0, 1.0, 1e12, 0.0, 0.0)
    power = 0.01
    for _ in range(200):
        inputs = _inputs(queue=0.0, sent=100e3, rate=100e3, downstream_price=0.0, power_w=power, gain=gain,
                         noise_w=noise)
        inputs = NodeInputs(**{**inputs.__dict__, "inbox": {1: inputs.inbox[1], 2: victim},
                               "neighbor_gain": {1: gain, 2: gain}})
        solution, _ = solver.step(inputs)
        power = solution.power_w
    # ... but only down to the floor (what a link needs alone: SNR 13 dB), not to p_min
    assert power == pytest.approx(floor_w, rel=1e-6)


def test_bad_backlog_options_are_reported_by_name():
    with pytest.raises(ValueError, match="prices"):
        LogRateSolver(LAYOUT, CHANNEL, optimizes_power=True, rate_sessions=(), rate_limits_bps={}, prices="queues")
    with pytest.raises(ValueError, match="needs utility 'log'"):
        LogRateSolver(LAYOUT, CHANNEL, optimizes_power=True, rate_sessions=(), rate_limits_bps={},
                      prices="backlog", utility="linear")


def test_a_transmitter_pays_for_the_links_it_would_drown_and_only_those():
    """e_i = Σ w_l over the announced links where ζ·G·p_i exceeds the tolerated interference T_l."""
    solver = _solver()
    gain, power = 1e-9, 0.01  # this node would put 1e-11 W at receivers 2 and 3
    drowned = LAYOUT.empty()  # receiver 2's link from node 5 tolerates 5e-12 W: drowned, weight 0.4 s
    drowned[LAYOUT.slots_start:LAYOUT.slots_start + 7] = (5.0, 0.0, 2.0, 1.0, 1.0, 5e-12, 0.4)
    safe = LAYOUT.empty()  # receiver 3's link from node 6 tolerates 5e-11 W: not drowned
    safe[LAYOUT.slots_start:LAYOUT.slots_start + 7] = (6.0, 0.0, 2.0, 1.0, 1.0, 5e-11, 0.9)
    base = _inputs(queue=10e3, sent=100e3, rate=100e3, downstream_price=0.3, power_w=power, gain=gain)
    inputs = NodeInputs(**{**base.__dict__, "inbox": {1: base.inbox[1], 2: drowned, 3: safe},
                           "neighbor_gain": {1: gain, 2: gain, 3: gain}})
    solver.step(inputs)  # first period: sets the base delay, own price 0
    solution, msg = solver.step(inputs)
    assert msg[LAYOUT.path_price][0] == pytest.approx(0.0 + 0.4 + 0.3)  # own delay + e_i + downstream
    assert solution.rates_bps[0] == pytest.approx(B / 0.7)
    off = _solver(collision_prices=False)
    off.step(inputs)
    _, msg = off.step(inputs)
    assert msg[LAYOUT.path_price][0] == pytest.approx(0.3)
