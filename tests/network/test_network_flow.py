"""Fluid data plane. The comments work out every expected number by hand from the model in flow.py."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env.errors import ActionError, SwarmEnvError
from swarm_env.network.flow import (
    advance_flow,
    fluid_delivered_rate_bps,
    link_load_bps,
    weighted_max_min_share,
)

A, B, C, D, E = range(5)
BIG_BUFFER = 1e9


def run(periods, queues, next_hop, link_rate, offered, src, dst, buffer, *, dt_s=1.0, active=None, **kw):
    """Chain ``periods`` calls of advance_flow and return the list of results."""
    s_count = len(offered)
    active = np.ones(s_count, dtype=bool) if active is None else np.asarray(active)
    out = []
    q = np.asarray(queues, dtype=float)
    for _ in range(periods):
        res = advance_flow(q, next_hop, link_rate, offered, src, dst, active, buffer, dt_s, **kw)
        out.append(res)
        q = res.queues_bits
    return out


# --------------------------------------------------------------------------- single path


def chain_rates() -> np.ndarray:
    # 0 -> 1 -> 2 -> 3, goodputs 300, 100 (the bottleneck), 200 bit/s
    g = np.zeros((4, 4))
    g[0, 1], g[1, 2], g[2, 3] = 300.0, 100.0, 200.0
    return g


CHAIN = np.array([[1, 2, 3, -1]])


def test_three_hop_path_steady_state_is_the_bottleneck_and_the_excess_drops_at_its_head():
    # dt = 1 s, 4 sub-steps of 0.25 s. Offered 150 bit/s: 37.5 bits per sub-step at node 0.
    # Per sub-step capacities: 0->1: 75, 1->2: 25, 2->3: 50. Buffer 200 bits per queue.
    # Period 1: sub 1: node 0 sends 37.5 to node 1.
    #           sub 2: node 1 sends 25 (12.5 left, + 37.5 = 50); node 2 now holds 25.
    #           sub 3: node 2 delivers 25; node 1 holds 62.5.   sub 4: delivers 25; node 1 holds 75.
    #           -> delivered 50, node 1 holds 75, node 2 holds 25.
    # Period 2 on: 4 x 25 = 100 delivered; node 1 grows by 4 x 12.5 = 50 per period: 125, 175,
    # then in period 4 it would reach 225 > 200, so 25 are dropped, then 50 per period.
    res = run(6, np.zeros((1, 4)), CHAIN, chain_rates(), [150.0], [0], [3], 200.0, n_substeps=4)
    assert [r.delivered_bits[0] for r in res] == [50.0, 100.0, 100.0, 100.0, 100.0, 100.0]
    assert [r.queues_bits[0, 1] for r in res] == [75.0, 125.0, 175.0, 200.0, 200.0, 200.0]
    assert [r.dropped_bits[0, 1] for r in res] == [0.0, 0.0, 0.0, 25.0, 50.0, 50.0]
    assert all(r.queues_bits[0, 0] == 0.0 and r.queues_bits[0, 2] == 25.0 for r in res)
    assert res[-1].throughput_bps[0] == pytest.approx(min(150.0, 100.0))
    # airtime. Node 0 uses 37.5/75 of every sub-step. Node 1 idles in sub-step 1, then saturates.
    # Node 2 sends 25 of 50 in sub-steps 3 and 4 (period 1), then in all 4.
    assert res[0].airtime.tolist() == [0.5, 0.75, 0.25, 0.0]
    assert res[-1].airtime.tolist() == [0.5, 1.0, 0.5, 0.0]
    assert res[-1].transmitting.tolist() == [True, True, True, False]
    # each node moves exactly what its link carries
    assert res[-1].link_carried_bits[0, 1] == 150.0
    assert res[-1].link_carried_bits[1, 2] == 100.0
    assert res[-1].link_carried_bits[2, 3] == 100.0
    assert res[-1].transmitted_bits[0].tolist() == [150.0, 100.0, 100.0, 0.0]


def test_three_hop_path_below_the_bottleneck_delivers_the_offered_rate():
    # Offered 80 bit/s = 20 bits per sub-step, under every link. The first bits reach node 3 in
    # sub-step 3, so period 1 delivers 2 x 20 = 40 bits. After that, 80 per period.
    res = run(3, np.zeros((1, 4)), CHAIN, chain_rates(), [80.0], [0], [3], 200.0, n_substeps=4)
    assert [r.delivered_bits[0] for r in res] == [40.0, 80.0, 80.0]
    assert all(r.dropped_bits.sum() == 0 for r in res)


@pytest.mark.parametrize("n_substeps", [3, 4, 7])
def test_steady_state_does_not_depend_on_the_substep_count(n_substeps):
    res = run(5, np.zeros((1, 4)), CHAIN, chain_rates(), [150.0], [0], [3], 200.0, n_substeps=n_substeps)
    assert res[-1].delivered_bits[0] == pytest.approx(100.0, rel=1e-12)
    assert res[-1].dropped_bits[0, 1] == pytest.approx(50.0, rel=1e-12)


def test_formula_on_a_single_path_is_min_of_offered_and_bottleneck():
    assert fluid_delivered_rate_bps([150.0], CHAIN, [0], [3], chain_rates()).tolist() == [100.0]
    assert fluid_delivered_rate_bps([80.0], CHAIN, [0], [3], chain_rates()).tolist() == [80.0]


# --------------------------------------------------------------------------- two sessions, one relay


def toy_rates() -> np.ndarray:
    g = np.zeros((5, 5))
    g[A, C] = g[B, C] = 1000.0
    g[C, E] = 300.0
    return g


SHARED = np.array([[C, -1, E, -1, -1], [-1, C, E, -1, -1]])  # A -> C -> E and B -> C -> E


def test_shared_relay_proportional_rule_scales_both_sessions_by_the_same_factor():
    # Offered 100 and 300 bit/s into C, whose link to E carries 300. C's weights are 100/300 and
    # 300/300, so its airtime splits 1 : 3, i.e. 1/4 and 3/4: 75 and 225 bit/s.
    # This is r_s * g/(r_1 + r_2) = r_s * 3/4. Sub-step 1 only fills C, so period 1 gets 3/4 of it.
    offered = [100.0, 300.0]
    res = run(3, np.zeros((2, 5)), SHARED, toy_rates(), offered, [A, B], [E, E], BIG_BUFFER, n_substeps=4)
    assert res[0].delivered_bits.tolist() == [56.25, 168.75]
    assert res[1].delivered_bits.tolist() == [75.0, 225.0]
    assert res[2].delivered_bits.tolist() == [75.0, 225.0]
    # MATH.md §1: r̂ = r · min(1, g / load) with load(C->E) = 400: [100·3/4, 300·3/4]
    formula = fluid_delivered_rate_bps([100.0, 300.0], SHARED, [A, B], [E, E], toy_rates())
    assert formula.tolist() == [75.0, 225.0]
    assert res[2].throughput_bps == pytest.approx(formula, rel=1e-12)
    # C is saturated. A and B use 100/1000 and 300/1000 of their radios. D and E are silent.
    assert res[2].airtime.tolist() == [0.1, 0.3, 1.0, 0.0, 0.0]
    assert res[2].airtime_by_session[:, C].tolist() == [0.25, 0.75]
    assert res[2].transmitting.tolist() == [True, True, True, False, False]
    carried = res[2].link_carried_bits
    assert (carried[A, C], carried[B, C], carried[C, E]) == (100.0, 300.0, 300.0)
    # C keeps what arrived (3 periods x 100 and x 300) minus what it delivered:
    # 300 - (56.25 + 75 + 75) = 93.75 and 900 - (168.75 + 225 + 225) = 281.25
    assert res[2].queues_bits[:, C].tolist() == [93.75, 281.25]


def test_shared_relay_max_min_rule_serves_the_light_session_in_full():
    # Equal weights: fair level 1/2 of C's airtime each. A needs only 100/300 = 1/3, so it gets all of
    # it (100 bit/s). B gets the other 2/3, which is 200 bit/s.
    res = run(
        3, np.zeros((2, 5)), SHARED, toy_rates(), [100.0, 300.0], [A, B], [E, E], BIG_BUFFER,
        n_substeps=4, airtime_rule="max_min",
    )
    # (2/3 of C's airtime is not exact in binary, hence approx)
    assert res[0].delivered_bits.tolist() == pytest.approx([75.0, 150.0], rel=1e-12)
    assert res[2].delivered_bits.tolist() == pytest.approx([100.0, 200.0], rel=1e-12)
    assert res[2].airtime_by_session[:, C].tolist() == pytest.approx([1 / 3, 2 / 3], rel=1e-12)


def test_equal_offered_rates_get_equal_shares_under_both_rules():
    for rule in ("proportional", "max_min"):
        res = run(
            3, np.zeros((2, 5)), SHARED, toy_rates(), [200.0, 200.0], [A, B], [E, E], BIG_BUFFER,
            n_substeps=4, airtime_rule=rule,
        )
        assert res[-1].delivered_bits.tolist() == [150.0, 150.0]


def test_one_radio_forwarding_two_sessions_on_different_links_couples_them():
    # A -> C -> E (C->E: 300 bit/s) and B -> C -> D (C->D: 150 bit/s), offered 100 and 300.
    # Airtime C needs at the offered rates: 100/300 + 300/150 = 7/3 > 1. Both sessions are scaled by
    # 3/7: 300/7 and 900/7 bit/s. The per-link formula sees no shared link, so it predicts
    # [100, min(300, 150)] = [100, 150].
    g = toy_rates()
    g[C, D] = 150.0
    table = np.array([[C, -1, E, -1, -1], [-1, C, D, -1, -1]])
    res = run(3, np.zeros((2, 5)), table, g, [100.0, 300.0], [A, B], [E, D], BIG_BUFFER, n_substeps=4)
    assert res[-1].delivered_bits == pytest.approx([300 / 7, 900 / 7], rel=1e-12)
    assert res[-1].airtime[C] == pytest.approx(1.0)
    formula = fluid_delivered_rate_bps([100.0, 300.0], table, [A, B], [E, D], g)
    assert formula.tolist() == [100.0, 150.0]


def test_session_throttled_upstream_leaves_its_unused_share_to_the_other():
    # A -> C is only 50 bit/s, so session 0 reaches C at 50, not at its offered 100.
    # At C (C->E = 300), session 0 needs 50/300 = 1/6 of the airtime. That is below its weighted
    # share, so it gets all of it, and session 1 gets 5/6, i.e. 250 bit/s.
    # The formula scales by the offered load instead: 300 · 300/400 = 225.
    # The simulator is ≥ the formula here, as the flow module documents.
    g = toy_rates()
    g[A, C] = 50.0
    res = run(3, np.zeros((2, 5)), SHARED, g, [100.0, 300.0], [A, B], [E, E], BIG_BUFFER, n_substeps=4)
    assert res[-1].delivered_bits == pytest.approx([50.0, 250.0], rel=1e-12)
    formula = fluid_delivered_rate_bps([100.0, 300.0], SHARED, [A, B], [E, E], g)
    assert formula.tolist() == [50.0, 225.0]
    assert np.all(res[-1].throughput_bps >= formula)


def test_link_load_sums_the_offered_rates_of_the_sessions_on_each_link():
    load = link_load_bps([100.0, 300.0], SHARED, [A, B], [E, E])
    expected = np.zeros((5, 5))
    expected[A, C], expected[B, C], expected[C, E] = 100.0, 300.0, 400.0
    assert np.array_equal(load, expected)


# --------------------------------------------------------------------------- buffers and broken routes


def one_hop(rate_bps: float) -> np.ndarray:
    g = np.zeros((2, 2))
    g[0, 1] = rate_bps
    return g


def test_buffer_overflow_drops_exactly_the_excess():
    # One hop at 100 bit/s, offered 300 bit/s, buffer 50 bits, one sub-step of 1 s.
    # Period 1: 0 + 300 in, 100 out -> 200 left -> 150 dropped, 50 kept.
    # Period 2: 50 + 300 in, 100 out -> 250 left -> 200 dropped, 50 kept.
    res = run(3, np.zeros((1, 2)), np.array([[1, -1]]), one_hop(100.0), [300.0], [0], [1], 50.0, n_substeps=1)
    assert [r.dropped_bits[0, 0] for r in res] == [150.0, 200.0, 200.0]
    assert [r.queues_bits[0, 0] for r in res] == [50.0, 50.0, 50.0]
    assert [r.delivered_bits[0] for r in res] == [100.0, 100.0, 100.0]
    # with 2 sub-steps of 0.5 s: 150 in, 50 out -> 100 -> drop 50; then 50 + 150 - 50 = 150 -> drop 100
    res2 = run(1, np.zeros((1, 2)), [[1, -1]], one_hop(100.0), [300.0], [0], [1], 50.0, n_substeps=2)
    assert res2[0].dropped_bits[0, 0] == 150.0
    assert res2[0].delivered_bits[0] == 100.0


@pytest.mark.parametrize(
    "table",
    [
        np.array([[C, -1, -1, -1, -1]]),  # C has no next hop: broken
        np.array([[C, -1, A, -1, -1]]),  # A -> C -> A: loop
    ],
)
def test_traffic_on_a_broken_or_looping_route_waits_at_the_source_until_the_buffer_is_full(table):
    # Offered 100 bit/s, buffer 250: the source queue holds 100, 200, then 250 (50 dropped).
    g = np.where(np.eye(5, dtype=bool), 0.0, 1000.0)
    res = run(3, np.zeros((1, 5)), table, g, [100.0], [A], [E], 250.0, n_substeps=2)
    assert [r.queues_bits[0, A] for r in res] == [100.0, 200.0, 250.0]
    assert [r.dropped_bits[0, A] for r in res] == [0.0, 0.0, 50.0]
    assert all(r.delivered_bits[0] == 0 and r.transmitted_bits.sum() == 0 for r in res)
    assert all(not r.transmitting.any() for r in res)


def test_zero_rate_link_holds_traffic():
    res = run(1, np.zeros((1, 2)), np.array([[1, -1]]), one_hop(0.0), [40.0], [0], [1], BIG_BUFFER)
    assert res[0].queues_bits[0, 0] == 40.0
    assert res[0].airtime[0] == 0.0


def test_inactive_session_injects_nothing_and_stale_queues_still_drain():
    # The session is stopped, with 30 bits at A (route A -> C -> E) and 40 stale bits at D, which
    # is off the path but still has a route D -> E. All links run at 100 bit/s, with 2 sub-steps
    # of 0.5 s (50 bits each).
    # Sub-step 1: A sends 30 to C, and D delivers 40. Sub-step 2: C delivers 30. Total 70.
    g = np.where(np.eye(5, dtype=bool), 0.0, 100.0)
    table = np.array([[C, -1, E, E, -1]])
    q0 = np.array([[30.0, 0.0, 0.0, 40.0, 0.0]])
    res = run(1, q0, table, g, [500.0], [A], [E], BIG_BUFFER, active=[False], n_substeps=2)
    assert res[0].offered_bits.tolist() == [0.0]
    assert res[0].delivered_bits.tolist() == [70.0]
    assert res[0].queues_bits.sum() == 0.0
    # A used 30/50 of sub-step 1, D 40/50 of sub-step 1, C 30/50 of sub-step 2; over the period:
    assert res[0].airtime.tolist() == pytest.approx([0.3, 0.0, 0.3, 0.4, 0.0])


# --------------------------------------------------------------------------- the airtime split


def test_weighted_max_min_share_by_hand():
    # equal weights: level 1/3; 0.2 fits; the other two split 0.8 -> 0.4 each
    assert weighted_max_min_share([0.2, 0.5, 0.9], [1, 1, 1]).tolist() == pytest.approx([0.2, 0.4, 0.4])
    # weights 1:2:1, needs 0.5 each: level θ = 1/4 gives 0.25, 0.5, 0.25 (the middle one exactly fits)
    assert weighted_max_min_share([0.5, 0.5, 0.5], [1, 2, 1]).tolist() == pytest.approx([0.25, 0.5, 0.25])
    # everything fits: each gets its need
    assert weighted_max_min_share([0.1, 0.2], [3, 1]).tolist() == pytest.approx([0.1, 0.2])
    # a weight-0 entry lives on the leftover: 0.3 first, then 0.4 of the remaining 0.7
    assert weighted_max_min_share([0.3, 0.4], [1, 0]).tolist() == pytest.approx([0.3, 0.4])
    assert weighted_max_min_share([0.8, 0.4], [1, 0]).tolist() == pytest.approx([0.8, 0.2])
    # rows are independent
    rows = weighted_max_min_share([[2.0, 2.0], [0.1, 2.0]], [[1, 3], [1, 1]])
    assert rows.ravel().tolist() == pytest.approx([0.25, 0.75, 0.1, 0.9])


# --------------------------------------------------------------------------- input errors


def flow_args(**over):
    args = dict(
        queues_bits=np.zeros((1, 2)),
        next_hop=np.array([[1, -1]]),
        link_rate_bps=one_hop(100.0),
        offered_bps=[10.0],
        sources=[0],
        destinations=[1],
        session_active=np.array([True]),
        buffer_bits=100.0,
        dt_s=1.0,
    )
    args.update(over)
    return args


@pytest.mark.parametrize(
    ("over", "exc", "field"),
    [
        ({"next_hop": np.array([[1, 2]])}, ActionError, r"next_hop\[0, 1\]"),
        ({"next_hop": np.array([[1]])}, ActionError, r"next_hop\.shape"),
        ({"queues_bits": np.array([[0.0, 5.0]])}, SwarmEnvError, r"queues_bits\[0, 1\]"),
        ({"queues_bits": np.array([[-1.0, 0.0]])}, SwarmEnvError, r"queues_bits\[0, 0\]"),
        ({"destinations": [0]}, SwarmEnvError, r"destinations\[0\]"),
        ({"sources": [2]}, SwarmEnvError, r"sources\[0\]"),
        ({"offered_bps": [-1.0]}, SwarmEnvError, r"offered_bps\[0\]"),
        ({"link_rate_bps": -one_hop(1.0)}, SwarmEnvError, r"link_rate_bps\[0, 1\]"),
        ({"buffer_bits": -1.0}, SwarmEnvError, r"buffer_bits\[0, 0\]"),
        ({"session_active": [1]}, SwarmEnvError, r"session_active"),
        ({"dt_s": 0.0}, SwarmEnvError, r"dt_s"),
    ],
)
def test_bad_inputs_are_rejected_naming_the_field(over, exc, field):
    with pytest.raises(exc, match=field):
        advance_flow(**flow_args(**over))


def test_bad_options_are_rejected():
    with pytest.raises(SwarmEnvError, match="airtime_rule"):
        advance_flow(**flow_args(), airtime_rule="fifo")
    with pytest.raises(SwarmEnvError, match="n_substeps"):
        advance_flow(**flow_args(), n_substeps=0)


def test_result_arrays_are_read_only():
    res = advance_flow(**flow_args())
    with pytest.raises(ValueError):
        res.queues_bits[0, 0] = 1.0
