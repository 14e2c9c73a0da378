"""The RL view's observation vectors and next-hop masks, from the Dict views of any number of agents.

One implementation serves the single RL env (`swarm_env.wrappers.rl`, the agents of one world) and
the batched world (every agent of B worlds in one (B·N)-row block): each row is an agent, with its
node index and its world, and the routing facts and radio range are looked up in that world.
The layout of the vectors is `swarm_env.wrappers.rl_layout`'s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numba import njit

from swarm_env.environment.observations import ROLE_ORDER
from swarm_env.scenario import Scenario
from swarm_env.wrappers.rl_layout import RLLayout

# physical scales of the features (see swarm_env.wrappers.rl_layout)
POWER_DB_SCALE = 10.0
SNR_DB_SCALE = 20.0
HOP_SCALE = 4.0
LOG_RATE_SPAN = 10.0  # a log rate is 1 + ln(r / R_b) / 10, floored at 0
OBS_LIMIT = 10.0

# why a next-hop choice is ruled out (the reasons the "raise" error names)
ALLOWED, EMPTY_SLOT, NO_SESSION, NOT_FORWARDING, OUT_OF_RANGE, LOOP = range(6)
_FAR = np.iinfo(np.int64).max // 2


@dataclass(frozen=True)
class RLStatics:
    """What the encoder needs of the scenario and the view's options (fixed for an env)."""

    layout: RLLayout
    num_nodes: int
    sources: np.ndarray
    destinations: np.ndarray
    p_max_dbm: np.ndarray
    min_rate_bps: np.ndarray
    raw_bps: float
    packet_bits: float
    centre_m: np.ndarray
    half_extent_m: np.ndarray
    position_scale_m: float
    max_speed_mps: float
    num_bands: int
    role_index: np.ndarray
    next_hop_mask: str

    @classmethod
    def of(cls, scenario: Scenario, layout: RLLayout, next_hop_mask: str) -> RLStatics:
        sc = scenario
        sources, destinations = sc.session_endpoints()
        lo, hi = np.asarray(sc.bounds.min_m, dtype=float), np.asarray(sc.bounds.max_m, dtype=float)
        return cls(
            layout=layout, num_nodes=sc.num_nodes, sources=sources, destinations=destinations,
            p_max_dbm=sc.power_limits_dbm()[1],
            min_rate_bps=np.array([s.min_rate_bps for s in sc.sessions], dtype=float),
            raw_bps=float(sc.channel.raw_bit_rate_bps), packet_bits=float(sc.channel.packet_bits),
            centre_m=(lo + hi) / 2.0, half_extent_m=np.maximum((hi - lo) / 2.0, 1e-9),
            position_scale_m=float(max(np.max(hi - lo), 1e-9)), max_speed_mps=float(sc.flight.max_speed_mps),
            num_bands=max(int(sc.channel.num_channels), 1),
            role_index=np.array([ROLE_ORDER.index(nd.role) for nd in sc.nodes]), next_hop_mask=next_hop_mask,
        )


@dataclass(frozen=True)
class EncodedObservations:
    """One row per agent: the observation vector, the next-hop mask and what each slot holds."""

    vector: np.ndarray  # (A, D) float32
    mask: np.ndarray  # (A, S, K+1) int8
    reason: np.ndarray  # (A, S, K) int8, why each choice is ruled out (ALLOWED ...)
    slot_nodes: np.ndarray  # (A, K) node index per neighbour slot, -1 empty
    slot_sessions: np.ndarray  # (A, S) session index per session slot, -1 empty


def _take_rows(arr: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """(A, C) ``arr[a, cols[a, c]]`` through one flat `np.take` (``take_along_axis`` on axis 1)."""
    arr = np.asarray(arr)
    flat = (np.arange(arr.shape[0])[:, None] * arr.shape[1] + cols).ravel()
    return np.take(arr.reshape(-1), flat).reshape(cols.shape)


def _blocks(columns: np.ndarray, features: tuple[tuple[str, int], ...]) -> dict[str, np.ndarray]:
    """Views of ``columns`` (A, width) per named feature, in the layout's order."""
    out, start = {}, 0
    for name, width in features:
        out[name] = columns[:, start:start + width]
        start += width
    return out


def route_facts(next_hop: np.ndarray, sources: np.ndarray, destinations: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the routing table says about every (session, node), as arrays (..., S, N) (leading axes:
    a batch of worlds):

    * ``chain_pos``: the node's position on the session's route walked from its source (until the
      destination, a missing hop or a repeat), −1 off it; the destination is left off;
    * ``join``: the position on that route where the node's own route first meets it (a large
      number when it never does), so the node's route passes through route node i iff
      ``join <= chain_pos[i]``;
    * ``hops``: hops from the node to the destination along its next hops (inf without a route).

    A destination forwards nothing: its own entry in the table is not read (the worlds set it to −1).
    """
    table = np.asarray(next_hop, dtype=np.int64)
    shape = table.shape
    s_count, n = shape[-2:]
    flat = np.ascontiguousarray(table.reshape(-1, n))  # one row per (world, session)
    reps = flat.shape[0] // max(s_count, 1)
    src = np.tile(np.asarray(sources, dtype=np.int64), reps)
    dst = np.tile(np.asarray(destinations, dtype=np.int64), reps)
    chain_pos, join, hops = _route_facts_rows(flat, src, dst, _FAR)
    return chain_pos.reshape(shape), join.reshape(shape), hops.reshape(shape)


@njit(cache=True)
def _route_facts_rows(flat, src, dst, far):
    """`route_facts` row by row: walk the route from the source, then give every node the join position
    and hop count of the node its next hop leads to (memoized along its own walk)."""
    rows, n = flat.shape
    chain_pos = np.full((rows, n), -1, dtype=np.int64)
    join = np.full((rows, n), far, dtype=np.int64)
    hops = np.full((rows, n), np.inf)
    state = np.zeros(n, dtype=np.int8)  # 0 unknown, 1 on the current walk, 2 settled
    walk = np.empty(n, dtype=np.int64)
    for r in range(rows):
        node, d = src[r], dst[r]
        pos = 0
        while node != d and chain_pos[r, node] < 0:  # the route from the source, until a repeat
            chain_pos[r, node] = pos
            pos += 1
            nxt = flat[r, node]
            if nxt < 0:
                break
            node = nxt
        state[:] = 0
        hops[r, d] = 0.0
        join[r, d] = far
        state[d] = 2
        for start in range(n):
            if state[start] == 2:
                continue
            # follow next hops until a settled node, a dead end or a cycle on this walk
            length = 0
            node = start
            while True:
                if state[node] == 2:
                    base_join, base_hops = join[r, node], hops[r, node]
                    break
                if state[node] == 1:  # a cycle: no node on it reaches the destination
                    base_join, base_hops = far, np.inf
                    break
                state[node] = 1
                walk[length] = node
                length += 1
                nxt = flat[r, node]
                if nxt < 0:
                    base_join, base_hops = far, np.inf
                    break
                node = nxt
            for k in range(length - 1, -1, -1):  # settle the walk backwards
                v = walk[k]
                if chain_pos[r, v] >= 0:
                    base_join = chain_pos[r, v]
                join[r, v] = base_join
                base_hops = base_hops + 1.0
                hops[r, v] = base_hops
                state[v] = 2
    return chain_pos, join, hops


def log_rate(rate_bps: np.ndarray, raw_bps: float) -> np.ndarray:
    floor = raw_bps * math.exp(-LOG_RATE_SPAN)
    return 1.0 + np.log(np.maximum(np.asarray(rate_bps, dtype=float), floor) / raw_bps) / LOG_RATE_SPAN


def encode_observations(st: RLStatics, arrays: Mapping[tuple[str, str], np.ndarray], idx: np.ndarray,
                        world: np.ndarray, facts: tuple[np.ndarray, np.ndarray, np.ndarray],
                        in_range_table: np.ndarray) -> EncodedObservations:
    """Encode A agents: ``arrays`` their Dict views stacked (A, ...) by (group, key), ``idx`` their
    node indices, ``world`` their worlds; ``facts`` the worlds' `route_facts` (W, S, N) and
    ``in_range_table`` the worlds' radio range (W, N, N)."""
    lay = st.layout
    K, S = lay.neighbor_slots, lay.session_slots
    A = idx.size
    chain_pos, join, hops = facts
    num_sessions = st.sources.size
    w_rows = world[:, None]

    def g(group: str, key: str) -> np.ndarray:
        return arrays[group, key]

    nb_id, gain_db = g("L3_network", "neighbor_id"), g("L1_physical", "gain_db").astype(float)
    kd = nb_id.shape[1]
    next_hop_obs = g("L3_network", "next_hop")  # (A, S_env), N = none
    noise_dbm = g("L1_physical", "noise_dbm")[:, 0].astype(float)

    # session slots
    if num_sessions <= S:
        sess = np.tile(np.arange(num_sessions), (A, 1))
    else:
        priority = np.full((A, num_sessions), 3)
        priority[st.destinations[None, :] == idx[:, None]] = 2
        priority[chain_pos[world, :, idx] >= 0] = 1
        priority[st.sources[None, :] == idx[:, None]] = 0
        keys = priority * num_sessions + np.arange(num_sessions)[None, :]
        sess = np.sort(np.argsort(keys, axis=1, kind="stable")[:, :S], axis=1)
    sess = np.concatenate([sess, np.full((A, S - sess.shape[1]), -1, dtype=np.int64)], axis=1)
    present_s = sess >= 0
    safe_s = np.where(present_s, sess, 0)
    slot_hop = np.where(present_s, _take_rows(next_hop_obs, safe_s), st.num_nodes)  # (A, S): N = none

    # neighbour slots: current next hops first, then strongest gain; listed strongest first
    if kd <= K:  # every neighbour gets a slot: only the listing order (gain, then table position) matters
        chosen = np.lexsort((np.broadcast_to(np.arange(kd), (A, kd)), -gain_db), axis=1)
    else:
        carries = np.zeros(nb_id.shape, dtype=bool)  # (A, Kd): the neighbour is a current next hop
        for j in range(S):
            carries |= nb_id == slot_hop[:, j:j + 1]
        order = np.lexsort((np.broadcast_to(np.arange(kd), (A, kd)), -gain_db, (~carries).astype(np.int8)), axis=1)
        chosen = order[:, :K]
        chosen_gain = _take_rows(gain_db, chosen)
        chosen = _take_rows(chosen, np.lexsort((chosen, -chosen_gain), axis=1))
    kc = chosen.shape[1]

    # the vector is written block by block into one float32 array (a float64 value cast once, as a
    # concatenation cast at the end would), then clipped in place: clipping commutes with the cast
    vec = np.zeros((A, lay.observation_size), dtype=np.float32)
    own_end = lay.own_size
    nb_end = own_end + K * lay.neighbor_size

    own_pos = g("L0_motion", "position_m").astype(float)
    nodes = _neighbor_block(
        vec, own_end, lay.neighbor_size, np.ascontiguousarray(chosen, dtype=np.int64), nb_id.astype(np.int64),
        _f64(g("L3_network", "neighbor_in_range")), _f64(g("L3_network", "neighbor_position_m")), own_pos,
        _f64(g("L3_network", "neighbor_distance_m")), gain_db, st.p_max_dbm[idx].astype(float), noise_dbm,
        _f64(g("L1_physical", "sinr_in_db")), _f64(g("L1_physical", "sinr_out_db")), _f64(g("messages", "valid")),
        np.log1p(np.maximum(_f64(g("messages", "age_steps")), 0.0)),
        np.ascontiguousarray(g("messages", "values"), dtype=np.float32),
        slot_hop.astype(np.int64), present_s, float(st.position_scale_m), SNR_DB_SCALE)
    in_range_obs = _take_rows(g("L3_network", "neighbor_in_range"), chosen).astype(float)

    # session slots' features
    def per_session(arr: np.ndarray) -> np.ndarray:  # (A, S_env) -> (A, S), 0 in empty slots
        return np.where(present_s, _take_rows(arr, safe_s).astype(float), 0.0)

    n = st.num_nodes
    at_me = ((w_rows * num_sessions + safe_s) * n + idx[:, None]).ravel()  # [world, session, me] in (W, S, N)
    me_chain = np.where(present_s, np.take(chain_pos.reshape(-1), at_me).reshape(A, S), -1)
    me_hops = np.where(present_s, np.take(hops.reshape(-1), at_me).reshape(A, S), np.inf)
    sinr_out_all = g("L1_physical", "sinr_out_db").astype(float)
    raw = st.raw_bps
    queue = per_session(g("L4_transport", "queue_bits")) / st.packet_bits
    _session_block(
        vec, nb_end, lay.session_size, present_s, per_session(g("L4_transport", "session_active")),
        per_session(g("L3_network", "is_source")), per_session(g("L3_network", "is_destination")),
        np.ascontiguousarray(me_chain), per_session(g("L3_network", "hop_index")), np.ascontiguousarray(me_hops),
        slot_hop.astype(np.int64), st.num_nodes, nb_id.astype(np.int64), sinr_out_all,
        *(log_rate(per_session(g("L4_transport", key)), raw)
          for key in ("source_rate_bps", "throughput_bps", "forwarded_bps", "dropped_bps")),
        np.log1p(np.maximum(queue, 0.0)), log_rate(st.min_rate_bps[safe_s], raw), HOP_SCALE, SNR_DB_SCALE)

    # own state
    own = _blocks(vec[:, :own_end], lay.own_features)
    own["tx_power_rel_db"][:] = (g("L1_physical", "tx_power_dbm").astype(float) - st.p_max_dbm[idx][:, None]
                                 ) / POWER_DB_SCALE
    own["interference_over_noise_db"][:] = (g("L1_physical", "interference_dbm").astype(float)
                                            - noise_dbm[:, None]) / SNR_DB_SCALE
    own["position"][:] = (own_pos - st.centre_m) / st.half_extent_m
    own["velocity"][:] = g("L0_motion", "velocity_mps").astype(float) / st.max_speed_mps
    own["battery"][:] = g("L0_motion", "battery_fraction")
    own["movable"][:] = 1.0 - g("L0_motion", "hold").astype(float)
    own["role"][np.arange(A), st.role_index[idx]] = 1.0
    own["sub_band"][:] = g("L1_physical", "sub_band").astype(float) / st.num_bands
    np.clip(vec, -OBS_LIMIT, OBS_LIMIT, out=vec)

    # the next-hop mask
    slot_nodes = np.full((A, K), -1, dtype=np.int64)
    slot_nodes[:, :kc] = nodes
    present_n = slot_nodes >= 0
    safe_n = np.where(present_n, slot_nodes, 0)
    if st.next_hop_mask == "global":
        forwards = me_chain >= 0  # (A, S)
        # (A, K): the neighbour decodes me at my full power
        in_range = np.take(in_range_table.reshape(-1), ((w_rows * n + idx[:, None]) * n + safe_n).ravel()
                           ).reshape(A, K)
        at_slot = ((world[:, None, None] * num_sessions + safe_s[:, :, None]) * n + safe_n[:, None, :]).ravel()
        cand_join = np.take(join.reshape(-1), at_slot).reshape(A, S, K)
        loops = cand_join <= me_chain[:, :, None]
    else:  # what the node's own observation tells it (controllers.rl_local.local_mask)
        hop_index = np.where(present_s, per_session(g("L3_network", "hop_index")), -1.0)
        is_dest = per_session(g("L3_network", "is_destination")) > 0
        forwards = present_s & (hop_index >= 0) & ~is_dest
        in_range = np.zeros((A, K), dtype=bool)
        in_range[:, :kc] = in_range_obs > 0
        loops = np.zeros((A, S, K), dtype=bool)
    reason, mask = _mask_reasons(present_n, present_s, np.ascontiguousarray(forwards), np.ascontiguousarray(in_range),
                                 np.ascontiguousarray(loops))
    return EncodedObservations(vector=vec, mask=mask, reason=reason, slot_nodes=slot_nodes, slot_sessions=sess)


def _f64(arr: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(arr, dtype=np.float64)


@njit(cache=True)
def _neighbor_block(vec, start, width, chosen, nb_id, in_range, nb_pos, own_pos, nb_dist, gain_db, p_max_dbm,
                    noise_dbm, sinr_in, sinr_out, valid, log_age, values, slot_hop, present_s, position_scale,
                    snr_scale):
    """Write each agent's neighbour slots (the `rl_layout.neighbor_features`, in order) into ``vec``
    from the Dict view's (A, Kd, ...) fields, slot c holding table entry ``chosen[a, c]``; returns
    the (A, Kc) node of each slot. The arithmetic is in float64, cast to float32 once per value."""
    agents, kc = chosen.shape
    s_slots = slot_hop.shape[1]
    m = values.shape[2]
    nodes = np.empty((agents, kc), dtype=np.int64)
    for a in range(agents):
        for c in range(kc):
            e = chosen[a, c]
            node = nb_id[a, e]
            nodes[a, c] = node
            o = start + c * width
            heard = in_range[a, e]
            vec[a, o] = 1.0
            vec[a, o + 1] = heard
            for k in range(3):
                rel = (nb_pos[a, e, k] - own_pos[a, k]) / position_scale
                vec[a, o + 2 + k] = rel if heard > 0 else 0.0
            vec[a, o + 5] = nb_dist[a, e] / position_scale
            vec[a, o + 6] = (gain_db[a, e] + p_max_dbm[a] - noise_dbm[a]) / snr_scale
            vec[a, o + 7] = sinr_in[a, e] / snr_scale
            vec[a, o + 8] = sinr_out[a, e] / snr_scale
            vec[a, o + 9] = valid[a, e]
            vec[a, o + 10] = log_age[a, e] if valid[a, e] > 0 else 0.0
            for j in range(s_slots):
                vec[a, o + 11 + j] = 1.0 if (node == slot_hop[a, j] and present_s[a, j]) else 0.0
            for j in range(m):
                vec[a, o + 11 + s_slots + j] = values[a, e, j]
    return nodes


@njit(cache=True)
def _mask_reasons(present_n, present_s, forwards, in_range, loops):
    """(A, S, K) why each next-hop choice is ruled out, the first that applies of: an empty slot, no
    session in the slot, the node does not forward it, the neighbour is out of range, the hop would
    loop; else ALLOWED. And the (A, S, K + 1) mask (the last choice, keep, always allowed)."""
    agents, slots = present_n.shape
    sessions = present_s.shape[1]
    reason = np.empty((agents, sessions, slots), dtype=np.int8)
    mask = np.ones((agents, sessions, slots + 1), dtype=np.int8)
    for a in range(agents):
        for s in range(sessions):
            for k in range(slots):
                if not present_n[a, k]:
                    why = EMPTY_SLOT
                elif not present_s[a, s]:
                    why = NO_SESSION
                elif not forwards[a, s]:
                    why = NOT_FORWARDING
                elif not in_range[a, k]:
                    why = OUT_OF_RANGE
                elif loops[a, s, k]:
                    why = LOOP
                else:
                    why = ALLOWED
                reason[a, s, k] = why
                mask[a, s, k] = why == ALLOWED
    return reason, mask


@njit(cache=True)
def _session_block(vec, start, width, present, active, is_source, is_destination, me_chain, hop_index, me_hops,
                   slot_hop, num_nodes, nb_id, sinr_out, log_source, log_throughput, log_forwarded, log_dropped,
                   log_queue, log_min_rate, hop_scale, snr_scale):
    """Write each agent's session slots (`rl_layout.SESSION_FEATURES`, in order) into ``vec`` from
    the (A, S) per-slot values (0 in empty slots) and the logs already taken; the next hop's SINR is
    its first entry in the neighbour table, 0 when it has none."""
    agents, slots = present.shape
    kd = nb_id.shape[1]
    for a in range(agents):
        for s in range(slots):
            o = start + s * width
            here = present[a, s]
            route = np.isfinite(me_hops[a, s])
            vec[a, o] = 1.0 if here else 0.0
            vec[a, o + 1] = active[a, s]
            vec[a, o + 2] = is_source[a, s]
            vec[a, o + 3] = is_destination[a, s]
            vec[a, o + 4] = 1.0 if me_chain[a, s] >= 0 else 0.0
            vec[a, o + 5] = hop_index[a, s] / hop_scale if here else 0.0
            vec[a, o + 6] = 1.0 if route else 0.0
            vec[a, o + 7] = (me_hops[a, s] if route else 0.0) / hop_scale
            vec[a, o + 8] = 1.0 if (here and slot_hop[a, s] < num_nodes) else 0.0
            sinr = 0.0
            for e in range(kd):
                if nb_id[a, e] == slot_hop[a, s]:
                    sinr = sinr_out[a, e] / snr_scale
                    break
            vec[a, o + 9] = sinr if here else 0.0
            vec[a, o + 10] = log_source[a, s] if here else 0.0
            vec[a, o + 11] = log_throughput[a, s] if here else 0.0
            vec[a, o + 12] = log_forwarded[a, s] if here else 0.0
            vec[a, o + 13] = log_dropped[a, s] if here else 0.0
            vec[a, o + 14] = log_queue[a, s]
            vec[a, o + 15] = log_min_rate[a, s] if here else 0.0
