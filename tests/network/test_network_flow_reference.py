"""`advance_flow` runs its sub-steps on the queues that can hold bits; this holds it, bit for bit, to
the plain loop over every (session, node) queue that the module docstring describes."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env.network.flow import MIN_LINK_RATE_BPS, advance_flow, weighted_max_min_share
from swarm_env.network.routing import routable_mask


def reference_flow(queues_bits, next_hop, link_rate_bps, offered_bps, sources, destinations, session_active,
                   buffer_bits, dt_s, *, n_substeps=10, airtime_rule="proportional", airtime_cap=None):
    """The data plane over all S × N queues at once, every sub-step (inputs assumed valid)."""
    link_rate = np.asarray(link_rate_bps, dtype=float)
    n = link_rate.shape[0]
    queues = np.array(queues_bits, dtype=float)
    s_count = queues.shape[0]
    table = np.asarray(next_hop, dtype=np.int64)
    src, dst = np.asarray(sources), np.asarray(destinations)
    buffer = np.broadcast_to(np.asarray(buffer_bits, dtype=float), (s_count, n))
    s_idx = np.arange(s_count)
    cap = np.ones(n) if airtime_cap is None else np.clip(np.asarray(airtime_cap, dtype=float), 0.0, 1.0)
    forwards = routable_mask(table, dst)
    forwards[s_idx, dst] = False
    hop = np.where(forwards, table, 0)
    rate = np.where(forwards, link_rate[np.arange(n)[None, :], hop], 0.0)
    can_send = rate >= MIN_LINK_RATE_BPS
    rate = np.where(can_send, rate, 0.0)
    tau_s = dt_s / n_substeps
    capacity_bits = rate * tau_s
    safe_capacity_bits = np.where(can_send, capacity_bits, 1.0)
    offered_now = np.where(session_active, np.asarray(offered_bps, dtype=float), 0.0)
    injected = offered_now * tau_s
    if airtime_rule == "proportional":
        weight = np.where(can_send, offered_now[:, None] / np.where(can_send, rate, 1.0), 0.0)
    else:
        weight = can_send.astype(float)
    arrival_index = (s_idx[:, None] * n + hop).ravel()
    offered_bits, delivered = np.zeros(s_count), np.zeros(s_count)
    transmitted, dropped, airtime = (np.zeros((s_count, n)) for _ in range(3))
    for _ in range(n_substeps):
        queues[s_idx, src] += injected
        offered_bits += injected
        need = np.where(can_send, queues / safe_capacity_bits, 0.0)
        share = weighted_max_min_share(need.T, weight.T, cap).T
        send = np.where(can_send & (share > 0) & (share >= need), queues, share * capacity_bits)
        queues -= send
        arrivals = np.bincount(arrival_index, weights=send.ravel(), minlength=s_count * n).reshape(s_count, n)
        delivered += arrivals[s_idx, dst]
        arrivals[s_idx, dst] = 0.0
        queues += arrivals
        excess = np.maximum(queues - buffer, 0.0)
        queues = np.where(excess > 0, buffer, queues)
        dropped += excess
        transmitted += send
        airtime += share
    carried = np.bincount((np.arange(n)[None, :] * n + hop).ravel(), weights=transmitted.ravel(),
                          minlength=n * n).reshape(n, n)
    return {"queues_bits": queues, "offered_bits": offered_bits, "delivered_bits": delivered,
            "transmitted_bits": transmitted, "dropped_bits": dropped, "airtime_by_session": airtime / n_substeps,
            "link_carried_bits": carried}


def random_case(rng: np.random.Generator) -> tuple[tuple, dict]:
    """Sessions sharing relays, loops and broken routes, links below the minimum rate, full buffers."""
    n = int(rng.integers(3, 40))
    s_count = int(rng.integers(1, 13))
    src = rng.integers(0, n, s_count)
    dst = (src + rng.integers(1, n, s_count)) % n
    table = rng.integers(-1, n, (s_count, n))
    table[table == np.arange(n)[None, :]] = -1
    hubs = rng.choice(n, min(n, 4), replace=False)  # relays many sessions share
    for s in range(s_count):  # a real path for most sessions, often through the hubs
        if rng.random() < 0.8:
            pool = np.setdiff1d(hubs if rng.random() < 0.6 else np.arange(n), [src[s], dst[s]])
            hops = rng.permutation(pool)[: int(rng.integers(0, min(6, pool.size) + 1))]
            path = [src[s], *hops.tolist(), dst[s]]
            table[s, path[:-1]] = path[1:]
    table[np.arange(s_count), dst] = -1
    rate = rng.choice([0.0, 1e-4, 50.0, 3e3, 2e4, 2.5e5], (n, n)) * rng.uniform(0.5, 1.5, (n, n))
    queues = np.where(rng.random((s_count, n)) < 0.2, rng.uniform(0.0, 5e4, (s_count, n)), 0.0)
    queues[np.arange(s_count), dst] = 0.0
    offered = rng.choice([0.0, 1e3, 2e4, 1e5, 3e5], s_count)
    active = rng.random(s_count) < 0.8
    buffer = rng.choice([np.inf, 8192.0, 5e4, 5e5])
    if rng.random() < 0.3:
        buffer = rng.choice([1e3, 3e4, np.inf], (s_count, n))
    kwargs = {"n_substeps": int(rng.integers(1, 12)), "airtime_rule": str(rng.choice(["proportional", "max_min"]))}
    if rng.random() < 0.5:
        kwargs["airtime_cap"] = rng.choice([0.0, 0.125, 0.6, 1.0], n)
    return (queues, table, rate, offered, src, dst, active, buffer, float(rng.choice([0.5, 1.0]))), kwargs


@pytest.mark.parametrize("seed", range(60))
def test_advance_flow_equals_the_full_loop_bit_for_bit(seed):
    args, kwargs = random_case(np.random.default_rng(seed))
    got = advance_flow(*args, **kwargs)
    want = reference_flow(*args, **kwargs)
    for name, value in want.items():
        np.testing.assert_array_equal(getattr(got, name), value, err_msg=name, strict=True)
    np.testing.assert_array_equal(got.airtime, np.minimum(want["airtime_by_session"].sum(axis=0), 1.0))


@pytest.mark.parametrize("seed", range(10))
def test_a_congested_hub_equals_the_full_loop(seed):
    # six sessions from six sources through one relay with slow, unequal links: the relay's radio is
    # overloaded every sub-step and shares by the water-fill, whose sums over sessions must run in
    # session order
    rng = np.random.default_rng(seed)
    n, s_count, hub = 13, 6, 12
    src, dst = np.arange(s_count), np.arange(s_count, 2 * s_count)
    table = np.full((s_count, n), -1)
    table[np.arange(s_count), src] = hub
    table[np.arange(s_count), hub] = dst
    rate = np.zeros((n, n))
    rate[src, hub] = rng.uniform(5e4, 2.5e5, s_count)
    rate[hub, dst] = rng.uniform(1e3, 3e4, s_count)
    queues = np.zeros((s_count, n))
    queues[:, hub] = rng.uniform(0.0, 2e4, s_count)
    offered = rng.uniform(1e4, 1e5, s_count)
    args = (queues, table, rate, offered, src, dst, np.ones(s_count, dtype=bool), 6e4, 1.0)
    kwargs = {"n_substeps": 7, "airtime_cap": np.full(n, rng.uniform(0.3, 1.0))}
    got = advance_flow(*args, **kwargs)
    want = reference_flow(*args, **kwargs)
    for name, value in want.items():
        np.testing.assert_array_equal(getattr(got, name), value, err_msg=name, strict=True)


def test_chained_periods_equal_the_full_loop():
    # queues carried over from period to period, on one table (the env's three passes per period
    # reuse the table: the forwarding mask comes from a cache then)
    args, kwargs = random_case(np.random.default_rng(1234))
    queues, rest = args[0], args[1:]
    mine, ref = queues, queues
    for _ in range(6):
        mine = advance_flow(mine, *rest, **kwargs).queues_bits
        ref = reference_flow(ref, *rest, **kwargs)["queues_bits"]
        np.testing.assert_array_equal(mine, ref)
