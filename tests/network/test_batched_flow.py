"""The batched data plane equals `advance_flow` world by world (the independent reference: the
single data plane called once per world on that world's inputs)."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from swarm_env.batched.flow import advance_flow_batched
from swarm_env.errors import ActionError, SwarmEnvError
from swarm_env.network.flow import advance_flow

FIELDS = ("queues_bits", "offered_bits", "delivered_bits", "transmitted_bits", "dropped_bits",
          "airtime_by_session", "airtime", "link_carried_bits")


def _random_worlds(rng, b, s, n):
    """B worlds with random tables (loops and missing hops included), some dead links, random
    queues, offers, buffers and airtime caps."""
    src = rng.choice(n, s, replace=True)
    dst = np.array([rng.choice([k for k in range(n) if k != src[j]]) for j in range(s)])
    table = rng.integers(-1, n, (b, s, n))
    table = np.where(table == np.arange(n), -1, table)
    chain = rng.random((b, s)) < 0.7  # most worlds route each session along a random loop-free path
    for k, j in np.argwhere(chain):
        relays = [int(v) for v in rng.permutation(n) if v not in (src[j], dst[j])][:rng.integers(0, 3)]
        order = [int(src[j]), *relays]
        for a, c in zip(order, [*order[1:], int(dst[j])], strict=True):
            table[k, j, a] = c
    table[:, np.arange(s), dst] = -1
    rate = rng.uniform(1e3, 3e5, (b, n, n)) * (rng.random((b, n, n)) < 0.8)
    rate[rng.random((b, n, n)) < 0.05] = 1e-4  # below MIN_LINK_RATE_BPS: dead
    queues = rng.uniform(0, 5e4, (b, s, n)) * (rng.random((b, s, n)) < 0.4)
    queues[:, np.arange(s), dst] = 0.0
    offered = rng.uniform(0, 2e5, (b, s))
    active = rng.random((b, s)) < 0.85
    buffer = np.where(rng.random((b, s, n)) < 0.2, rng.uniform(1e3, 2e4, (b, s, n)), np.inf)
    cap = rng.uniform(0.2, 1.0, (b, n))
    return queues, table, rate, offered, src, dst, active, buffer, cap


@pytest.mark.parametrize("rule", ["proportional", "max_min"])
@pytest.mark.parametrize("dead", [False, True])
@pytest.mark.parametrize("shape", [(64, 2, 6), (16, 4, 10), (8, 3, 32)])
def test_batched_flow_equals_advance_flow_per_world(rule, dead, shape):
    b, s, n = shape
    rng = np.random.default_rng(zlib.crc32(repr((rule, dead, shape)).encode()))
    queues, table, rate, offered, src, dst, active, buffer, cap = _random_worlds(rng, b, s, n)
    for _ in range(3):  # three periods, each on the last one's queues
        out = advance_flow_batched(queues, table, rate, offered, src, dst, active, buffer, 1.0, n_substeps=6,
                                   airtime_rule=rule, airtime_cap=cap, attempt_dead_links=dead)
        for k in range(b):
            ref = advance_flow(queues[k], table[k], rate[k], offered[k], src, dst, active[k], buffer[k], 1.0,
                               n_substeps=6, airtime_rule=rule, airtime_cap=cap[k], attempt_dead_links=dead)
            got = out.world(k)
            for field in FIELDS:
                np.testing.assert_allclose(getattr(got, field), getattr(ref, field), rtol=1e-12, atol=1e-9,
                                           err_msg=f"world {k} {field}")
        assert out.delivered_bits.sum() > 0  # the worlds carry traffic
        queues = out.queues_bits


def test_bad_batched_flow_inputs_name_the_field():
    rng = np.random.default_rng(0)
    queues, table, rate, offered, src, dst, active, buffer, _ = _random_worlds(rng, 4, 2, 6)
    bad = table.copy()
    bad[2, 1, 3] = 3
    with pytest.raises(ActionError, match=r"next_hop\[2, 1, 3\]: got 3"):
        advance_flow_batched(queues, bad, rate, offered, src, dst, active, buffer, 1.0)
    bad[2, 1, 3] = 9
    with pytest.raises(ActionError, match=r"next_hop\[2, 1, 3\]: got 9; allowed: -1"):
        advance_flow_batched(queues, bad, rate, offered, src, dst, active, buffer, 1.0)
    with pytest.raises(SwarmEnvError, match=r"session_active"):
        advance_flow_batched(queues, table, rate, offered, src, dst, active[:2], buffer, 1.0)
    held = queues.copy()
    held[1, 0, dst[0]] = 5.0
    with pytest.raises(SwarmEnvError, match=rf"queues_bits\[1, 0, {dst[0]}\]"):
        advance_flow_batched(held, table, rate, offered, src, dst, active, buffer, 1.0)
    with pytest.raises(SwarmEnvError, match=r"airtime_rule"):
        advance_flow_batched(queues, table, rate, offered, src, dst, active, buffer, 1.0, airtime_rule="fifo")
