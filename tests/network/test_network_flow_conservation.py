"""Properties of the data plane over random topologies, tables, rates and buffers (hypothesis).

The main one is bit conservation per session: offered + previous queue = delivered + dropped + new queue.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_env.network.flow import AIRTIME_RULES, advance_flow

REL = 1e-9  # floating-point rounding over a few hundred additions


@st.composite
def network_case(draw):
    n = draw(st.integers(2, 7))
    s_count = draw(st.integers(1, 3))
    src = np.array([draw(st.integers(0, n - 1)) for _ in range(s_count)])
    dst = np.array([draw(st.sampled_from([k for k in range(n) if k != src[s]])) for s in range(s_count)])
    # arbitrary tables: good routes, broken ones (-1) and loops
    hop_choices = [st.sampled_from([-1] + [k for k in range(n) if k != i]) for i in range(n)]
    table = np.array([[draw(c) for c in hop_choices] for _ in range(s_count)])
    rate_values = st.one_of(st.just(0.0), st.floats(1.0, 1e6, allow_nan=False))
    link_rate = np.array(draw(st.lists(rate_values, min_size=n * n, max_size=n * n))).reshape(n, n)
    # bits and bit/s: 0, or from a milli-bit up (subnormal floats would only test float underflow)
    amount = st.one_of(st.just(0.0), st.floats(1e-3, 1e6))
    offered = np.array(draw(st.lists(amount, min_size=s_count, max_size=s_count)))
    queues = np.array(draw(st.lists(amount, min_size=s_count * n, max_size=s_count * n)))
    queues = queues.reshape(s_count, n)
    queues[np.arange(s_count), dst] = 0.0
    buffer_values = st.one_of(st.just(np.inf), st.just(0.0), st.floats(1.0, 1e6))
    buffer = np.array(draw(st.lists(buffer_values, min_size=s_count * n, max_size=s_count * n)))
    buffer = buffer.reshape(s_count, n)
    active = np.array(draw(st.lists(st.booleans(), min_size=s_count, max_size=s_count)))
    dt_s = draw(st.sampled_from([0.1, 0.5, 1.0, 2.0]))
    n_substeps = draw(st.integers(1, 6))
    rule = draw(st.sampled_from(AIRTIME_RULES))
    periods = draw(st.integers(1, 3))
    return dict(
        queues=queues, table=table, link_rate=link_rate, offered=offered, src=src, dst=dst,
        active=active, buffer=buffer, dt_s=dt_s, n_substeps=n_substeps, rule=rule, periods=periods,
    )


@settings(max_examples=300, deadline=None)
@given(network_case())
def test_bits_are_conserved_and_physical_limits_hold(case):
    q = case["queues"]
    n = q.shape[1]
    rate = case["link_rate"].copy()
    np.fill_diagonal(rate, 0.0)
    hop = np.where(case["table"] >= 0, case["table"], 0)
    for _ in range(case["periods"]):
        res = advance_flow(
            q, case["table"], case["link_rate"], case["offered"], case["src"], case["dst"],
            case["active"], case["buffer"], case["dt_s"],
            n_substeps=case["n_substeps"], airtime_rule=case["rule"],
        )
        before = case["offered"] * case["dt_s"] * case["active"] + q.sum(axis=1)
        after = res.delivered_bits + res.dropped_bits.sum(axis=1) + res.queues_bits.sum(axis=1)
        assert np.allclose(before, after, rtol=REL, atol=1e-6), (before, after)
        assert np.allclose(res.offered_bits, case["offered"] * case["dt_s"] * case["active"], rtol=REL)

        assert np.all(res.queues_bits >= 0) and np.all(res.queues_bits <= case["buffer"])
        assert np.all(res.dropped_bits >= 0) and np.all(res.delivered_bits >= 0)
        assert np.all(res.airtime_by_session >= 0)
        assert np.all(res.airtime_by_session.sum(axis=0) <= 1 + 1e-12)
        assert np.all((res.airtime >= 0) & (res.airtime <= 1))
        # a radio moves bits at its link's goodput for exactly the airtime it used
        link_of_queue = rate[np.arange(n)[None, :], hop]
        expected = res.airtime_by_session * link_of_queue * case["dt_s"]
        assert np.allclose(res.transmitted_bits, expected, rtol=REL, atol=1e-6)
        assert np.array_equal(res.transmitted_bits > 0, res.airtime_by_session > 0)
        # links carry what their transmitters sent
        assert np.isclose(res.link_carried_bits.sum(), res.transmitted_bits.sum(), rtol=REL, atol=1e-6)
        # destinations absorb, never queue
        assert np.all(res.queues_bits[np.arange(q.shape[0]), case["dst"]] == 0)
        q = res.queues_bits
