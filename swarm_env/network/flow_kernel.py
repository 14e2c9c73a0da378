"""The data plane's sub-step loop, compiled (numba): one implementation for the single world and the batch.

`swarm_env.network.flow.advance_flow` and `swarm_env.batched.flow.advance_flow_batched` prepare
each world's (S, N) queues, links, rates and weights with numpy and hand them here. The loop runs
per sub-step and per radio, where numpy would launch some fifty small array operations per sub-step;
at 1 000 nodes and 125 sessions the data plane took 13 ms a call in numpy and takes well under one
here (``python -m swarm_env.benchmark --large``).

The arithmetic is the model of `swarm_env.network.flow`'s docstring, written so that every float is
the one numpy's vectorized form gave: per-node sums run over the queues in (session, node) order,
exactly as ``np.bincount`` accumulates them, and each formula keeps numpy's operand order.
Only the queues that can hold bits this period (``_reachable_queues``) are stepped; every other queue
stays empty, sends nothing and gets no airtime.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _reachable_queues(queues, hop, can_send, src, dst):
    """(S·N,) bool: queues that start non-empty, each session's source and destination, and the
    queues their links lead to, transitively."""
    s_count, n = queues.shape
    member = np.zeros(s_count * n, dtype=np.bool_)
    stack = np.empty(s_count * n, dtype=np.int64)
    top = 0
    for s in range(s_count):
        for i in range(n):
            j = s * n + i
            if (queues[s, i] > 0 or i == src[s] or i == dst[s]) and not member[j]:
                member[j] = True
                stack[top] = j
                top += 1
    while top:
        top -= 1
        j = stack[top]
        s, i = j // n, j % n
        if can_send[s, i]:
            t = s * n + hop[s, i]
            if not member[t]:
                member[t] = True
                stack[top] = t
                top += 1
    return member


@njit(cache=True)
def _water_fill(need, w, node, capacity, n, s_count):
    """min(need, θ_node·w) per listed queue, θ_node the largest level that fits the node's capacity
    (a weighted water-fill); ``w`` is already scaled to each node's largest weight."""
    size = need.size
    share = np.zeros(size)
    open_ = np.empty(size, dtype=np.bool_)
    any_open = False
    for j in range(size):
        open_[j] = w[j] > 0 and need[j] > 0
        any_open = any_open or open_[j]
    remaining = capacity.copy()
    wsum = np.zeros(n)
    used = np.zeros(n)
    for _ in range(s_count + 1):
        wsum[:] = 0.0
        for j in range(size):
            wsum[node[j]] += w[j] if open_[j] else 0.0
        fitted = False
        for j in range(size):
            if open_[j] and need[j] * wsum[node[j]] <= remaining[node[j]] * w[j]:
                share[j] = need[j]
                open_[j] = False
                fitted = True
                used[node[j]] += need[j]
        if not fitted:
            break
        any_open = False
        for j in range(size):
            any_open = any_open or open_[j]
        if not any_open:  # all served in full
            return share
        for k in range(n):
            remaining[k] = max(remaining[k] - used[k], 0.0)
            used[k] = 0.0
    wsum[:] = 0.0
    for j in range(size):
        wsum[node[j]] += w[j] if open_[j] else 0.0
    for j in range(size):
        if open_[j]:
            fraction = w[j] / wsum[node[j]] if wsum[node[j]] > 0 else 0.0
            share[j] = remaining[node[j]] * fraction
    return share


@njit(cache=True)
def _max_min_share(need, scaled, node, cap, n, s_count):
    """The weighted water-fill, then the airtime left at each radio shared equally by the queues that
    still need some (`swarm_env.network.flow.weighted_max_min_share` on the listed queues)."""
    share = _water_fill(need, scaled, node, cap, n, s_count)
    size = need.size
    residual = need - share
    wants = np.zeros(size)
    any_wants = False
    for j in range(size):
        if residual[j] > 0:
            wants[j] = 1.0
            any_wants = True
    if not any_wants:
        return share
    given = np.zeros(n)
    for j in range(size):
        given[node[j]] += share[j]
    leftover = np.empty(n)
    for k in range(n):
        leftover[k] = max(cap[k] - given[k], 0.0)
    room = False
    for j in range(size):
        room = room or (wants[j] > 0 and leftover[node[j]] > 0)
    if not room:
        return share
    return share + _water_fill(residual, wants, node, leftover, n, s_count)


@njit(cache=True)
def flow_substeps(queues, hop, can_send, rate, tau_s, weight, injected_bits, src, dst, buffer, cap, n_substeps,
                  attempts_dead):
    """One world's sub-step loop on its (S, N) arrays.

    Returns the queues, transmitted, dropped and airtime-sum (S, N) arrays and the offered and
    delivered (S,) bits of the period.
    """
    s_count, n = queues.shape
    member = _reachable_queues(queues, hop, can_send, src, dst)
    members = np.flatnonzero(member)  # (session, node) order
    size = members.size
    position = np.full(s_count * n, size, dtype=np.int64)
    for u in range(size):
        position[members[u]] = u
    node = members % n
    session = members // n
    w_max = np.zeros(n)
    for k in range(n):
        if s_count:
            w_max[k] = weight[0, k]
            for s in range(1, s_count):
                w_max[k] = max(w_max[k], weight[s, k])
    can = np.empty(size, dtype=np.bool_)
    cap_bits = np.empty(size)
    safe_cap_bits = np.empty(size)
    buffer_u = np.empty(size)
    scaled = np.zeros(size)
    dead = np.empty(size, dtype=np.bool_)
    q = np.empty(size)
    target = np.empty(size, dtype=np.int64)
    for u in range(size):
        s, i = session[u], node[u]
        can[u] = can_send[s, i]
        cap_bits[u] = rate[s, i] * tau_s
        safe_cap_bits[u] = cap_bits[u] if can[u] else 1.0
        buffer_u[u] = buffer[s, i]
        if w_max[i] > 0:
            scaled[u] = weight[s, i] / w_max[i]
        dead[u] = attempts_dead[s, i]
        q[u] = queues[s, i]
        # where sent bits go: a queue, a sink per session at its destination, or nowhere
        if not can[u]:
            target[u] = size
        elif hop[s, i] == dst[s]:
            target[u] = size + 1 + s
        else:
            target[u] = position[s * n + hop[s, i]]
    src_pos = np.empty(s_count, dtype=np.int64)
    for s in range(s_count):
        src_pos[s] = position[s * n + src[s]]
    offered_bits = np.zeros(s_count)
    delivered = np.zeros(s_count)
    sent_u = np.zeros(size)
    dropped_u = np.zeros(size)
    airtime_u = np.zeros(size)
    need = np.empty(size)
    send = np.empty(size)
    arrivals = np.empty(size + 1 + s_count)
    for _ in range(n_substeps):
        for s in range(s_count):
            q[src_pos[s]] += injected_bits[s]
            offered_bits[s] += injected_bits[s]
        for u in range(size):
            need[u] = q[u] / safe_cap_bits[u] if can[u] else 0.0
            if dead[u] and q[u] > 0:  # a dead link never empties its backlog: it wants the whole period
                need[u] = 1.0
        share = _max_min_share(need, scaled, node, cap, n, s_count)
        arrivals[:] = 0.0
        for u in range(size):
            # a queue granted its whole need empties exactly; a dead link's attempts move nothing
            send[u] = q[u] if (can[u] and share[u] > 0 and share[u] >= need[u]) else share[u] * cap_bits[u]
            q[u] -= send[u]
            arrivals[target[u]] += send[u]
        for s in range(s_count):
            delivered[s] += arrivals[size + 1 + s]
        for u in range(size):
            q[u] += arrivals[u]
            excess = max(q[u] - buffer_u[u], 0.0)
            q[u] = min(q[u], buffer_u[u])
            dropped_u[u] += excess
            sent_u[u] += send[u]
            airtime_u[u] += share[u]
    q_out = queues.copy()
    sent = np.zeros((s_count, n))
    dropped = np.zeros((s_count, n))
    airtime = np.zeros((s_count, n))
    for u in range(size):
        s, i = session[u], node[u]
        q_out[s, i] = q[u]
        sent[s, i] = sent_u[u]
        dropped[s, i] = dropped_u[u]
        airtime[s, i] = airtime_u[u]
    return q_out, sent, dropped, airtime, offered_bits, delivered


@njit(cache=True)
def flow_substeps_batch(queues, hop, can_send, rate, tau_s, weight, injected_bits, src, dst, buffer, cap,
                        n_substeps, attempts_dead):
    """`flow_substeps` for each of B worlds: (B, S, N) arrays, (B, S) injections, (B, N) caps."""
    b_count, s_count, n = queues.shape
    q_out = np.empty((b_count, s_count, n))
    sent = np.empty((b_count, s_count, n))
    dropped = np.empty((b_count, s_count, n))
    airtime = np.empty((b_count, s_count, n))
    offered = np.empty((b_count, s_count))
    delivered = np.empty((b_count, s_count))
    for b in range(b_count):
        q_b, sent_b, dropped_b, airtime_b, offered_b, delivered_b = flow_substeps(
            queues[b], hop[b], can_send[b], rate[b], tau_s, weight[b], injected_bits[b], src, dst, buffer[b], cap[b],
            n_substeps, attempts_dead[b])
        q_out[b] = q_b
        sent[b] = sent_b
        dropped[b] = dropped_b
        airtime[b] = airtime_b
        offered[b] = offered_b
        delivered[b] = delivered_b
    return q_out, sent, dropped, airtime, offered, delivered


def run_substeps(queues: np.ndarray, hop: np.ndarray, can_send: np.ndarray, rate: np.ndarray, tau_s: float,
                 weight: np.ndarray, injected_bits: np.ndarray, src: np.ndarray, dst: np.ndarray, buffer: np.ndarray,
                 cap: np.ndarray, n_substeps: int, attempts_dead: np.ndarray) -> tuple[np.ndarray, ...]:
    """The sub-step loop on one world's (S, N) arrays or a batch's (B, S, N) arrays: the inputs made
    contiguous and typed (one compiled signature each), the buffer broadcast to the queues' shape."""
    kernel = flow_substeps if queues.ndim == 2 else flow_substeps_batch
    return kernel(
        np.ascontiguousarray(queues, dtype=np.float64), np.ascontiguousarray(hop, dtype=np.int64),
        np.ascontiguousarray(can_send, dtype=np.bool_), np.ascontiguousarray(rate, dtype=np.float64), float(tau_s),
        np.ascontiguousarray(weight, dtype=np.float64), np.ascontiguousarray(injected_bits, dtype=np.float64),
        np.ascontiguousarray(src, dtype=np.int64), np.ascontiguousarray(dst, dtype=np.int64),
        np.ascontiguousarray(np.broadcast_to(buffer, queues.shape), dtype=np.float64),
        np.ascontiguousarray(cap, dtype=np.float64), int(n_substeps),
        np.ascontiguousarray(attempts_dead, dtype=np.bool_))
