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
    others = np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=np.int64).reshape(n, n - 1)
    if num_slots >= n - 1:
        return others
    received = gain.T.copy()  # [i, j]: gain from j to i
    np.fill_diagonal(received, -np.inf)
    strongest = np.argpartition(-received, num_slots - 1, axis=1)[:, :num_slots]
    return np.sort(strongest, axis=1)


def build_views(v: ViewInputs, lay: Layout, bounds_low: np.ndarray, bounds_high: np.ndarray) -> list[dict]:
    """One observation dict per node (float32 arrays, inside the observation spaces)."""
    n, _s, k = lay.num_nodes, lay.num_sessions, lay.num_slots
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
    vel = np.clip(v.velocities_mps, -MAX_SPEED_OBS_MPS, MAX_SPEED_OBS_MPS)
    sinr_lo, sinr_hi = SINR_DB_RANGE
    msg_values = v.inbox.values[rows, slots]  # (N,K,M)
    msg_valid = v.inbox.valid[rows, slots]
    msg_age = v.inbox.age_steps[rows, slots]
    next_hop_obs = np.where(v.next_hop < 0, n, v.next_hop)  # (S,N)
    is_source = (v.sources[:, None] == np.arange(n)[None, :])  # (S,N)
    is_dest = (v.destinations[:, None] == np.arange(n)[None, :])
    knows_throughput = is_source | is_dest
    noise_dbm = float(_db(np.array(v.noise_w))) + 30.0
    views = []
    for i in range(n):
        role = np.zeros(4, dtype=np.int8)
        role[ROLE_ORDER.index(v.roles[i])] = 1
        views.append({
            "L0_motion": {
                "position_m": pos[i].astype(f32),
                "velocity_mps": vel[i].astype(f32),
                "battery_fraction": np.array([v.battery_fraction[i]], dtype=f32),
                "hold": np.array([1.0 if v.fixed[i] else 0.0], dtype=f32),
            },
            "L1_physical": {
                "tx_power_dbm": np.array([v.tx_power_dbm[i]], dtype=f32),
                "noise_dbm": np.array([noise_dbm], dtype=f32),
                "interference_dbm": np.array([_db(v.received_interference_w[i]) + 30.0], dtype=f32).clip(DB_FLOOR),
                "gain_db": _db(gain_in[i]).astype(f32),
                "sinr_in_db": np.clip(_db(sinr_in[i]), sinr_lo, sinr_hi).astype(f32),
                "sinr_out_db": np.clip(_db(sinr_out[i]), sinr_lo, sinr_hi).astype(f32),
            },
            "L3_network": {
                "neighbor_id": slots[i].astype(np.int64),
                "neighbor_in_range": in_range[i].astype(np.int8),
                "neighbor_position_m": nb_pos[i].astype(f32),
                "neighbor_distance_m": nb_dist[i].astype(f32),
                "next_hop": next_hop_obs[:, i].astype(np.int64),
                "hop_index": v.hop_index[:, i].astype(f32),
                "role": role,
                "is_source": is_source[:, i].astype(np.int8),
                "is_destination": is_dest[:, i].astype(np.int8),
            },
            "L4_transport": {
                "session_active": v.session_active.astype(np.int8),
                "source_rate_bps": np.where(is_source[:, i], v.source_rate_bps, 0.0).astype(f32),
                "queue_bits": v.queues_bits[:, i].astype(f32),
                "throughput_bps": np.where(knows_throughput[:, i], v.throughput_bps, 0.0).astype(f32),
                "forwarded_bps": v.forwarded_bps[:, i].astype(f32),
                "dropped_bps": v.dropped_bps[:, i].astype(f32),
            },
            "messages": {
                "values": msg_values[i].astype(f32),
                "valid": msg_valid[i].astype(np.int8),
                "age_steps": msg_age[i].astype(f32),
            },
        })
    return views
