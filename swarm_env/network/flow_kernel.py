"""The data plane's sub-step loop, compiled (numba): one implementation for the single world and the batch.

`swarm_env.network.flow.advance_flow` and `swarm_env.batched.flow.advance_flow_batched` prepare
each world's (S, N) queues, links, rates and weights with numpy and hand them here. The loop runs
per sub-step and per radio, where numpy would launch some fifty small array operations per sub-step;
at 1 000 nodes and 125 sessions the loop took about 13 ms a call in numpy and takes about 1.5 ms here
(``python -m swarm_env.benchmark --large`` times the whole step).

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
def _reachable_queues(queues, hop, can_send, src, dst, member, stack):
    """Marks in ``member`` (S·N,) the queues that start non-empty, each session's source and
    destination, and the queues their links lead to, transitively."""
    s_count, n = queues.shape
    member[:s_count * n] = False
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


@njit(cache=True)
def _water_fill(need, w, node, capacity, n, s_count, size, share, open_, remaining, wsum, used):
    """min(need, θ_node·w) per listed queue (the first ``size`` entries), θ_node the largest level
    that fits the node's capacity (a weighted water-fill); ``w`` is already scaled to each node's
    largest weight. Writes ``share``; the other arrays are scratch."""
    for j in range(size):
        share[j] = 0.0
        open_[j] = w[j] > 0 and need[j] > 0
    for k in range(n):
        remaining[k] = capacity[k]
        used[k] = 0.0
    for _ in range(s_count + 1):
        wsum[:n] = 0.0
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
            return
        for k in range(n):
            remaining[k] = max(remaining[k] - used[k], 0.0)
            used[k] = 0.0
    wsum[:n] = 0.0
    for j in range(size):
        wsum[node[j]] += w[j] if open_[j] else 0.0
    for j in range(size):
        if open_[j]:
            fraction = w[j] / wsum[node[j]] if wsum[node[j]] > 0 else 0.0
            share[j] = remaining[node[j]] * fraction


@njit(cache=True)
def _max_min_share(need, scaled, node, cap, n, s_count, size, share, extra, residual, wants, open_, node_a,
                   node_b, node_c, node_d):
    """The weighted water-fill, then the airtime left at each radio shared equally by the queues that
    still need some (`swarm_env.network.flow.weighted_max_min_share` on the listed queues). Writes
    ``share``; the other arrays are scratch."""
    _water_fill(need, scaled, node, cap, n, s_count, size, share, open_, node_a, node_b, node_c)
    any_wants = False
    for j in range(size):
        residual[j] = need[j] - share[j]
        wants[j] = 1.0 if residual[j] > 0 else 0.0
        any_wants = any_wants or residual[j] > 0
    if not any_wants:
        return
    leftover = node_d
    leftover[:n] = 0.0
    for j in range(size):
        leftover[node[j]] += share[j]
    for k in range(n):
        leftover[k] = max(cap[k] - leftover[k], 0.0)
    room = False
    for j in range(size):
        room = room or (wants[j] > 0 and leftover[node[j]] > 0)
    if not room:
        return
    _water_fill(residual, wants, node, leftover, n, s_count, size, extra, open_, node_a, node_b, node_c)
    for j in range(size):
        share[j] = share[j] + extra[j]


@njit(cache=True)
def _world_substeps(queues, hop, can_send, rate, tau_s, weight, injected_bits, src, dst, buffer, cap, n_substeps,
                    attempts_dead, q_out, sent, dropped, airtime, offered_bits, delivered, work_f, work_i, work_b):
    """One world's sub-step loop on its (S, N) arrays, written into the (S, N) outputs ``q_out``,
    ``sent``, ``dropped``, ``airtime`` (the sum over sub-steps) and the (S,) ``offered_bits`` and
    ``delivered``. ``work_f`` (20, W) float, ``work_i`` (4, W) int and ``work_b`` (3, W) bool, with
    W = S·N + S + 1 + N, are scratch, so that a batch allocates them once."""
    s_count, n = queues.shape
    member = work_b[0]
    _reachable_queues(queues, hop, can_send, src, dst, member, work_i[2])
    members = work_i[0]
    size = 0
    for j in range(s_count * n):
        if member[j]:
            members[size] = j
            size += 1
    position = work_i[1]
    for u in range(size):
        position[members[u]] = u
    node, target = work_i[2], work_i[3]
    w_max = work_f[0]
    for k in range(n):
        w_max[k] = 0.0
        if s_count:
            w_max[k] = weight[0, k]
            for s in range(1, s_count):
                w_max[k] = max(w_max[k], weight[s, k])
    cap_bits, safe_cap_bits, buffer_u, scaled, q = work_f[1], work_f[2], work_f[3], work_f[4], work_f[5]
    sent_u, dropped_u, airtime_u, need, send = work_f[6], work_f[7], work_f[8], work_f[9], work_f[10]
    arrivals, share, extra = work_f[11], work_f[12], work_f[13]
    residual, wants = work_f[14], work_f[15]
    node_a, node_b, node_c, node_d = work_f[16], work_f[17], work_f[18], work_f[19]
    can, dead, open_ = work_b[1], work_b[2], work_b[0]
    for u in range(size):
        j = members[u]
        s, i = j // n, j % n
        node[u] = i
        can[u] = can_send[s, i]
        cap_bits[u] = rate[s, i] * tau_s
        safe_cap_bits[u] = cap_bits[u] if can[u] else 1.0
        buffer_u[u] = buffer[s, i]
        scaled[u] = weight[s, i] / w_max[i] if w_max[i] > 0 else 0.0
        dead[u] = attempts_dead[s, i]
        q[u] = queues[s, i]
        sent_u[u] = 0.0
        dropped_u[u] = 0.0
        airtime_u[u] = 0.0
        # where sent bits go: a queue, a sink per session at its destination, or nowhere
        if not can[u]:
            target[u] = size
        elif hop[s, i] == dst[s]:
            target[u] = size + 1 + s
        else:
            target[u] = position[s * n + hop[s, i]]
    for s in range(s_count):
        offered_bits[s] = 0.0
        delivered[s] = 0.0
    for _ in range(n_substeps):
        for s in range(s_count):
            q[position[s * n + src[s]]] += injected_bits[s]
            offered_bits[s] += injected_bits[s]
        for u in range(size):
            need[u] = q[u] / safe_cap_bits[u] if can[u] else 0.0
            if dead[u] and q[u] > 0:  # a dead link never empties its backlog: it wants the whole period
                need[u] = 1.0
        _max_min_share(need, scaled, node, cap, n, s_count, size, share, extra, residual, wants, open_, node_a,
                       node_b, node_c, node_d)
        arrivals[:size + 1 + s_count] = 0.0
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
    for s in range(s_count):
        for i in range(n):
            q_out[s, i] = queues[s, i]
            sent[s, i] = 0.0
            dropped[s, i] = 0.0
            airtime[s, i] = 0.0
    for u in range(size):
        j = members[u]
        s, i = j // n, j % n
        q_out[s, i] = q[u]
        sent[s, i] = sent_u[u]
        dropped[s, i] = dropped_u[u]
        airtime[s, i] = airtime_u[u]


_WORK_FLOATS, _WORK_INTS, _WORK_BOOLS = 20, 4, 3


@njit(cache=True)
def flow_substeps_batch(queues, hop, can_send, rate, tau_s, weight, injected_bits, src, dst, buffer, cap,
                        n_substeps, attempts_dead):
    """The sub-step loop of each of B worlds: (B, S, N) arrays, (B, S) injections, (B, N) caps, and
    per world (B,) the sub-step length ``tau_s`` and count ``n_substeps``.

    Returns the queues, transmitted, dropped and airtime-sum (B, S, N) arrays and the offered and
    delivered (B, S) bits of the period.
    """
    b_count, s_count, n = queues.shape
    q_out = np.empty((b_count, s_count, n))
    sent = np.empty((b_count, s_count, n))
    dropped = np.empty((b_count, s_count, n))
    airtime = np.empty((b_count, s_count, n))
    offered = np.empty((b_count, s_count))
    delivered = np.empty((b_count, s_count))
    width = s_count * n + s_count + 1 + n
    work_f = np.empty((_WORK_FLOATS, width))
    work_i = np.empty((_WORK_INTS, width), dtype=np.int64)
    work_b = np.empty((_WORK_BOOLS, width), dtype=np.bool_)
    for b in range(b_count):
        _world_substeps(queues[b], hop[b], can_send[b], rate[b], tau_s[b], weight[b], injected_bits[b], src, dst,
                        buffer[b], cap[b], n_substeps[b], attempts_dead[b], q_out[b], sent[b], dropped[b], airtime[b],
                        offered[b], delivered[b], work_f, work_i, work_b)
    return q_out, sent, dropped, airtime, offered, delivered


def run_substeps(queues: np.ndarray, hop: np.ndarray, can_send: np.ndarray, rate: np.ndarray,
                 tau_s: float | np.ndarray, weight: np.ndarray, injected_bits: np.ndarray, src: np.ndarray,
                 dst: np.ndarray, buffer: np.ndarray, cap: np.ndarray, n_substeps: int | np.ndarray,
                 attempts_dead: np.ndarray) -> tuple[np.ndarray, ...]:
    """The sub-step loop on one world's (S, N) arrays (scalar ``tau_s`` and ``n_substeps``) or a
    batch's (B, S, N) arrays (both (B,)): the inputs made contiguous and typed (one compiled signature),
    the buffer broadcast to the queues' shape."""
    if queues.ndim == 2:  # one world: a batch of one
        out = run_substeps(queues[None], hop[None], can_send[None], rate[None], np.array([tau_s]), weight[None],
                           injected_bits[None], src, dst, np.broadcast_to(buffer, queues.shape)[None], cap[None],
                           np.array([n_substeps]), attempts_dead[None])
        return tuple(arr[0] for arr in out)
    return flow_substeps_batch(
        _arg(queues, np.float64), _arg(hop, np.int64), _arg(can_send, np.bool_), _arg(rate, np.float64),
        _arg(tau_s, np.float64), _arg(weight, np.float64), _arg(injected_bits, np.float64), _arg(src, np.int64),
        _arg(dst, np.int64), _arg(np.broadcast_to(buffer, queues.shape), np.float64), _arg(cap, np.float64),
        _arg(n_substeps, np.int64), _arg(attempts_dead, np.bool_))


def _arg(arr: object, dtype: type) -> np.ndarray:
    """A C-contiguous, writable array of ``dtype`` (copied only when needed): one compiled signature."""
    return np.require(np.asarray(arr, dtype=dtype), requirements=("C", "W"))
