"""Building each agent's register-plane view from the world's truth (see `spaces` for the fields).

A node sees its own state, per-neighbor radio measurements (like a real radio's neighbor table),
its own queues and routes, and the messages it received. Nothing else of other nodes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm_env.environment.spaces import DB_FLOOR, MAX_SPEED_OBS_MPS, SINR_DB_RANGE, Layout
from swarm_env.messages import Inbox

ROLE_ORDER = ("source", "relay", "destination", "ground")


@dataclass(frozen=True)
class ViewInputs:
    """The truth the views are cut from (all arrays in node index order)."""

    positions_m: np.ndarray  # (N,3)
    velocities_mps: np.ndarray  # (N,3)
    battery_fraction: np.ndarray  # (N,)
    fixed: np.ndarray  # (N,) bool: hold mode or ground
    tx_power_dbm: np.ndarray  # (N,)
    noise_w: float
    received_interference_w: np.ndarray  # (N,)
    gain: np.ndarray  # (N,N)
    sinr: np.ndarray  # (N,N)
    in_range: np.ndarray  # (N,N) bool, [i, k]: k hears i
    next_hop: np.ndarray  # (S,N), -1 none
    hop_index: np.ndarray  # (S,N), -1 off path
    sub_band: np.ndarray  # (N,) the channel plan's sub-band of each transmitter
    roles: tuple[str, ...]
    sources: np.ndarray  # (S,)
    destinations: np.ndarray  # (S,)
    session_active: np.ndarray  # (S,)
    source_rate_bps: np.ndarray  # (S,)
    queues_bits: np.ndarray  # (S,N)
    throughput_bps: np.ndarray  # (S,)
    forwarded_bps: np.ndarray  # (S,N)
    dropped_bps: np.ndarray  # (S,N)
    inbox: Inbox


def _db(x: np.ndarray, floor: float = DB_FLOOR) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.maximum(10.0 * np.log10(np.maximum(x, 0.0)), floor)


def neighbor_slots(gain: np.ndarray, num_slots: int) -> np.ndarray:
    """(N, K) node indices of each node's neighbor slots, in index order.

    With K >= N−1 every other node has a fixed slot; otherwise a node keeps the K strongest
    (by received gain, what its radio measures) and lists them in index order.
    """
    n = gain.shape[0]
    if num_slots >= n - 1:  # row i: 0..i-1, i+1..n-1
        others = np.arange(n - 1, dtype=np.int64)[None, :]
        return others + (others >= np.arange(n)[:, None])
    received = gain.T.copy()  # [i, j]: gain from j to i
    np.fill_diagonal(received, -np.inf)
    strongest = np.argpartition(-received, num_slots - 1, axis=1)[:, :num_slots]
    return np.sort(strongest, axis=1)


def build_views(v: ViewInputs, lay: Layout, bounds_low: np.ndarray, bounds_high: np.ndarray) -> list[dict]:
    """One observation dict per node (float32 arrays, inside the observation spaces)."""
    n, k = lay.num_nodes, lay.num_slots
    f32 = np.float32
    slots = neighbor_slots(v.gain, k)  # (N, K)
    rows = np.arange(n)[:, None]
    gain_in = v.gain[slots, rows]  # gain from neighbor to me
    sinr_in = v.sinr[slots, rows]
    sinr_out = v.sinr[rows, slots]
    in_range = v.in_range[slots, rows]
    nb_pos = v.positions_m[slots]  # (N,K,3)
    nb_dist = np.linalg.norm(nb_pos - v.positions_m[:, None, :], axis=2)
    pos = np.clip(v.positions_m, bounds_low, bounds_high)
    nb_pos = np.clip(nb_pos, bounds_low, bounds_high)
    # a neighbor's position is known only from its beacons: nodes out of radio range report zeros
    nb_pos = np.where(in_range[..., None], nb_pos, 0.0)
    nb_dist = np.where(in_range, nb_dist, 0.0)
    vel = np.clip(v.velocities_mps, -MAX_SPEED_OBS_MPS, MAX_SPEED_OBS_MPS)
    sinr_lo, sinr_hi = SINR_DB_RANGE
    msg_values = v.inbox.values[rows, slots]  # (N,K,M)
    msg_valid = v.inbox.valid[rows, slots]
    msg_age = v.inbox.age_steps[rows, slots]
    next_hop_obs = np.where(v.next_hop < 0, n, v.next_hop)  # (S,N)
    is_source = (v.sources[:, None] == np.arange(n)[None, :])  # (S,N)
    is_dest = (v.destinations[:, None] == np.arange(n)[None, :])
    knows_throughput = is_source | is_dest
    noise_dbm = np.array([float(_db(np.array(v.noise_w))) + 30.0], dtype=f32)
    # every conversion is done once for all nodes; the loop below only slices
    roles = np.zeros((n, 4), dtype=np.int8)
    roles[np.arange(n), [ROLE_ORDER.index(r) for r in v.roles]] = 1
    battery = v.battery_fraction.astype(f32)[:, None]
    hold = v.fixed.astype(f32)[:, None]
    tx_dbm = v.tx_power_dbm.astype(f32)[:, None]
    band32 = np.asarray(v.sub_band).astype(f32)[:, None]
    intf_dbm = np.maximum(_db(v.received_interference_w) + 30.0, DB_FLOOR).astype(f32)[:, None]
    gain_db = _db(gain_in).astype(f32)
    sinr_in_db = np.clip(_db(sinr_in), sinr_lo, sinr_hi).astype(f32)
    sinr_out_db = np.clip(_db(sinr_out), sinr_lo, sinr_hi).astype(f32)
    pos32, vel32, nb_pos32, nb_dist32 = pos.astype(f32), vel.astype(f32), nb_pos.astype(f32), nb_dist.astype(f32)
    in_range8, slots64 = in_range.astype(np.int8), slots.astype(np.int64)
    next_hop64 = next_hop_obs.T.astype(np.int64)  # (N, S)
    hop32 = v.hop_index.T.astype(f32)
    is_source8, is_dest8 = is_source.T.astype(np.int8), is_dest.T.astype(np.int8)
    active8 = v.session_active.astype(np.int8)
    rate32 = np.where(is_source, v.source_rate_bps[:, None], 0.0).T.astype(f32)
    queue32 = v.queues_bits.T.astype(f32)
    thr32 = np.where(knows_throughput, v.throughput_bps[:, None], 0.0).T.astype(f32)
    fwd32, drop32 = v.forwarded_bps.T.astype(f32), v.dropped_bps.T.astype(f32)
    msg32, valid8, age32 = msg_values.astype(f32), msg_valid.astype(np.int8), msg_age.astype(f32)
    views = []
    for i in range(n):
        views.append({
            "L0_motion": {"position_m": pos32[i], "velocity_mps": vel32[i], "battery_fraction": battery[i],
                          "hold": hold[i]},
            "L1_physical": {"tx_power_dbm": tx_dbm[i], "sub_band": band32[i], "noise_dbm": noise_dbm.copy(),
                            "interference_dbm": intf_dbm[i],
                            "gain_db": gain_db[i], "sinr_in_db": sinr_in_db[i], "sinr_out_db": sinr_out_db[i]},
            "L3_network": {"neighbor_id": slots64[i], "neighbor_in_range": in_range8[i],
                           "neighbor_position_m": nb_pos32[i], "neighbor_distance_m": nb_dist32[i],
                           "next_hop": next_hop64[i], "hop_index": hop32[i], "role": roles[i],
                           "is_source": is_source8[i], "is_destination": is_dest8[i]},
            "L4_transport": {"session_active": active8.copy(), "source_rate_bps": rate32[i], "queue_bits": queue32[i],
                             "throughput_bps": thr32[i], "forwarded_bps": fwd32[i], "dropped_bps": drop32[i]},
            "messages": {"values": msg32[i], "valid": valid8[i], "age_steps": age32[i]},
        })
    return views
