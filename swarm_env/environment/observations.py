"""Building each agent's register-plane view from the world's truth (see `spaces` for the fields).

A node sees its own state, per-neighbor radio measurements (like a real radio's neighbor table),
its own queues and routes, and the messages it received. Nothing else of other nodes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from swarm_env.environment.spaces import DB_FLOOR, MAX_SPEED_OBS_MPS, SINR_DB_RANGE, Layout
from swarm_env.messages import CompactInbox, Inbox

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
    inbox: Inbox | CompactInbox


def _db(x: np.ndarray, floor: float = DB_FLOOR) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.maximum(10.0 * np.log10(np.maximum(x, 0.0)), floor)


# from this many nodes on, the K strongest senders are kept in one compiled pass (`_strongest_senders`,
# equal to argpartition's choice): 3x faster at 1 000 nodes, slower on small worlds
_COMPILED_SLOTS_FROM = 64


def neighbor_slots(gain: np.ndarray, num_slots: int) -> np.ndarray:
    """(..., N, K) node indices of each node's neighbor slots, in index order.

    With K >= N−1 every other node has a fixed slot; otherwise a node keeps the K strongest
    (by received gain, what its radio measures) and lists them in index order. Leading axes (a
    batch of worlds) are allowed; each row is selected on its own.
    """
    n = gain.shape[-1]
    if num_slots >= n - 1:  # row i: 0..i-1, i+1..n-1
        others = np.arange(n - 1, dtype=np.int64)[None, :]
        fixed = others + (others >= np.arange(n)[:, None])
        return np.broadcast_to(fixed, (*gain.shape[:-2], n, n - 1))
    if n < _COMPILED_SLOTS_FROM:
        received = np.swapaxes(gain, -1, -2).copy()  # [i, j]: gain from j to i
        received[..., np.arange(n), np.arange(n)] = -np.inf
        return np.sort(_strongest_by_argpartition(received, num_slots), axis=-1)
    lead = gain.shape[:-2]
    flat_gain = np.ascontiguousarray(gain).reshape(-1, n, n)
    strongest, unique = _strongest_senders(flat_gain, num_slots)
    ties = np.argwhere(~unique)  # (world, node) rows whose K-th and (K+1)-th strongest tie
    if ties.size:
        received = flat_gain[ties[:, 0], :, ties[:, 1]].copy()  # (T, N): row [t, j] is the gain from j
        received[np.arange(ties.shape[0]), ties[:, 1]] = -np.inf
        strongest[ties[:, 0], ties[:, 1]] = _strongest_by_argpartition(received, num_slots)
    return np.sort(strongest, axis=-1).reshape(*lead, n, num_slots)


def _strongest_by_argpartition(received: np.ndarray, k: int) -> np.ndarray:
    """(..., K) the columns of the K largest of each row of ``received`` (a receiver's gains, its own
    entry −inf), in argpartition's order: the definition the compiled pass reproduces."""
    return np.argpartition(-received, k - 1, axis=-1)[..., :k]


@njit(cache=True)
def _strongest_senders(gain, k):
    """(W, N, K) each receiver's K strongest senders (gain [w, j, i] from j to i, itself excluded),
    in no particular order, and (W, N) whether that set is unique (its K-th largest gain above the
    (K+1)-th). One pass over the senders' rows keeps every receiver's K + 1 largest, sorted."""
    worlds, n, _ = gain.shape
    out = np.empty((worlds, n, k), dtype=np.int64)
    unique = np.empty((worlds, n), dtype=np.bool_)
    top = np.empty((n, k + 1))
    top_col = np.empty((n, k + 1), dtype=np.int64)
    for w in range(worlds):
        top[:] = -np.inf
        top_col[:] = -1
        for j in range(n):
            for i in range(n):
                if i == j:
                    continue
                v = np.float64(gain[w, j, i])
                if v > top[i, k] or top_col[i, k] < 0:
                    p = k
                    while p > 0 and (v > top[i, p - 1] or top_col[i, p - 1] < 0):
                        top[i, p] = top[i, p - 1]
                        top_col[i, p] = top_col[i, p - 1]
                        p -= 1
                    top[i, p] = v
                    top_col[i, p] = j
        for i in range(n):
            unique[w, i] = top[i, k - 1] > top[i, k] or top_col[i, k] < 0
            for p in range(k):
                out[w, i, p] = top_col[i, p]
    return out, unique


# the view's fields, (group, key), in the order of the observation dict
VIEW_FIELDS = (
    ("L0_motion", ("position_m", "velocity_mps", "battery_fraction", "hold")),
    ("L1_physical", ("tx_power_dbm", "sub_band", "noise_dbm", "interference_dbm", "gain_db", "sinr_in_db",
                     "sinr_out_db")),
    ("L3_network", ("neighbor_id", "neighbor_in_range", "neighbor_position_m", "neighbor_distance_m", "next_hop",
                    "hop_index", "role", "is_source", "is_destination")),
    ("L4_transport", ("session_active", "source_rate_bps", "queue_bits", "throughput_bps", "forwarded_bps",
                      "dropped_bps")),
    ("messages", ("values", "valid", "age_steps")),
)


class _SlotGather:
    """Each node's K neighbour slots gathered out of (..., N, N[, ...]) matrices through flat indices
    (one `np.take` per matrix, several times faster than `take_along_axis` on small rows)."""

    def __init__(self, slots: np.ndarray) -> None:
        self.shape = slots.shape  # (..., N, K)
        n, k = slots.shape[-2:]
        s = slots.reshape(-1, n, k).astype(np.int64)
        world = np.arange(s.shape[0])[:, None, None]
        node = np.arange(n)[None, :, None]
        self.n = n
        self.out_of = ((world * n + node) * n + s).ravel()  # [.., i, slots[i, k]]: what i sends
        self.into = ((world * n + s) * n + node).ravel()  # [.., slots[i, k], i]: what i receives
        self.node = (world * n + s).ravel()  # [.., slots[i, k]]: the neighbour's own row

    def out(self, matrix: np.ndarray) -> np.ndarray:
        return np.take(np.asarray(matrix).reshape(-1), self.out_of).reshape(self.shape)

    def incoming(self, matrix: np.ndarray) -> np.ndarray:
        return np.take(np.asarray(matrix).reshape(-1), self.into).reshape(self.shape)

    def rows(self, per_node: np.ndarray) -> np.ndarray:
        """(..., N, F) per-node rows -> (..., N, K, F), the neighbours' rows."""
        arr = np.asarray(per_node)
        return np.take(arr.reshape(-1, arr.shape[-1]), self.node, axis=0).reshape(*self.shape, arr.shape[-1])

    def messages(self, inbox: Any) -> np.ndarray:
        """(..., N, K, M): the newest message each node holds from each neighbour slot, [.., i, slots[i, k]]."""
        rows = inbox.gather_rows(self.out_of)
        return rows.reshape(*self.shape, rows.shape[-1])


@njit(cache=True)
def _neighbor_positions(positions, slots, in_range, lo, hi):
    """(W, N, K, 3) each slot's neighbour position clipped to the bounds, and (W, N, K) its distance
    (unclipped positions), both 0 for a neighbour out of radio range."""
    worlds, n, k = slots.shape
    nb_pos = np.zeros((worlds, n, k, 3))
    nb_dist = np.zeros((worlds, n, k))
    for w in range(worlds):
        for i in range(n):
            for c in range(k):
                if not in_range[w, i, c]:
                    continue
                j = slots[w, i, c]
                dx = positions[w, j, 0] - positions[w, i, 0]
                dy = positions[w, j, 1] - positions[w, i, 1]
                dz = positions[w, j, 2] - positions[w, i, 2]
                nb_dist[w, i, c] = np.sqrt(dx * dx + dy * dy + dz * dz)
                for a in range(3):
                    nb_pos[w, i, c, a] = min(max(positions[w, j, a], lo[a]), hi[a])
    return nb_pos, nb_dist


def view_arrays(v: ViewInputs, lay: Layout, bounds_low: np.ndarray, bounds_high: np.ndarray
                ) -> dict[tuple[str, str], np.ndarray]:
    """Every node's view as arrays (..., N, ...) keyed by (group, key): float32 or int arrays inside
    the observation spaces. The arrays of ``v`` may carry leading axes (a batch of worlds, with
    ``v.inbox`` holding arrays of the same leading axes); the static facts (roles, sessions) do not."""
    n, k = lay.num_nodes, lay.num_slots
    f32 = np.float32
    lead = np.shape(v.positions_m)[:-2]
    slots = neighbor_slots(v.gain, k)  # (..., N, K)
    pick = _SlotGather(slots)
    gain_in = pick.incoming(v.gain)  # gain from neighbor to me
    sinr_in = pick.incoming(v.sinr)
    sinr_out = pick.out(v.sinr)
    in_range = pick.incoming(v.in_range)
    positions = np.asarray(v.positions_m)
    pos = np.clip(positions, bounds_low, bounds_high)
    # a neighbor's position is known only from its beacons: nodes out of radio range report zeros
    nb_pos, nb_dist = _neighbor_positions(
        np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, n, 3),
        np.array(slots.reshape(-1, n, k), dtype=np.int64, order="C"),
        np.require(in_range, np.bool_, ("C", "W")).reshape(-1, n, k),
        np.asarray(bounds_low, dtype=np.float64).reshape(3), np.asarray(bounds_high, dtype=np.float64).reshape(3))
    nb_pos, nb_dist = nb_pos.reshape(*lead, n, k, 3), nb_dist.reshape(*lead, n, k)
    vel = np.clip(v.velocities_mps, -MAX_SPEED_OBS_MPS, MAX_SPEED_OBS_MPS)
    sinr_lo, sinr_hi = SINR_DB_RANGE
    msg_values = pick.messages(v.inbox)  # (..., N, K, M)
    msg_valid = pick.out(v.inbox.valid)
    msg_age = pick.out(v.inbox.age_steps)
    next_hop_obs = np.where(v.next_hop < 0, n, v.next_hop)  # (..., S, N)
    is_source = (v.sources[:, None] == np.arange(n)[None, :])  # (S, N)
    is_dest = (v.destinations[:, None] == np.arange(n)[None, :])
    knows_throughput = is_source | is_dest
    noise_dbm = np.array([float(_db(np.array(v.noise_w))) + 30.0], dtype=f32)
    roles = np.zeros((n, 4), dtype=np.int8)
    roles[np.arange(n), [ROLE_ORDER.index(r) for r in v.roles]] = 1
    s_count = len(v.sources)

    def per_node(arr: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:  # a fact every node holds a copy of
        return np.ascontiguousarray(np.broadcast_to(arr, (*lead, n, *shape)))

    def sessions_last(arr: np.ndarray) -> np.ndarray:  # (..., S, N) -> (..., N, S)
        return np.swapaxes(arr, -1, -2)

    source_rate = np.asarray(v.source_rate_bps)[..., :, None]
    throughput = np.asarray(v.throughput_bps)[..., :, None]
    return {
        ("L0_motion", "position_m"): pos.astype(f32),
        ("L0_motion", "velocity_mps"): vel.astype(f32),
        ("L0_motion", "battery_fraction"): np.asarray(v.battery_fraction).astype(f32)[..., None],
        ("L0_motion", "hold"): per_node(np.asarray(v.fixed).astype(f32)[:, None], (1,)),
        ("L1_physical", "tx_power_dbm"): np.asarray(v.tx_power_dbm).astype(f32)[..., None],
        ("L1_physical", "sub_band"): np.asarray(v.sub_band).astype(f32)[..., None],
        ("L1_physical", "noise_dbm"): per_node(noise_dbm, (1,)),
        ("L1_physical", "interference_dbm"): np.maximum(_db(v.received_interference_w) + 30.0, DB_FLOOR).astype(
            f32)[..., None],
        ("L1_physical", "gain_db"): _db(gain_in).astype(f32),
        ("L1_physical", "sinr_in_db"): np.clip(_db(sinr_in), sinr_lo, sinr_hi).astype(f32),
        ("L1_physical", "sinr_out_db"): np.clip(_db(sinr_out), sinr_lo, sinr_hi).astype(f32),
        ("L3_network", "neighbor_id"): slots.astype(np.int64),
        ("L3_network", "neighbor_in_range"): in_range.astype(np.int8),
        ("L3_network", "neighbor_position_m"): nb_pos.astype(f32),
        ("L3_network", "neighbor_distance_m"): nb_dist.astype(f32),
        ("L3_network", "next_hop"): sessions_last(next_hop_obs).astype(np.int64),
        ("L3_network", "hop_index"): sessions_last(v.hop_index).astype(f32),
        ("L3_network", "role"): per_node(roles, (4,)),
        ("L3_network", "is_source"): per_node(is_source.T.astype(np.int8), (s_count,)),
        ("L3_network", "is_destination"): per_node(is_dest.T.astype(np.int8), (s_count,)),
        ("L4_transport", "session_active"): np.ascontiguousarray(np.broadcast_to(
            np.asarray(v.session_active).astype(np.int8)[..., None, :], (*lead, n, s_count))),
        ("L4_transport", "source_rate_bps"): sessions_last(np.where(is_source, source_rate, 0.0)).astype(f32),
        ("L4_transport", "queue_bits"): sessions_last(v.queues_bits).astype(f32),
        ("L4_transport", "throughput_bps"): sessions_last(np.where(knows_throughput, throughput, 0.0)).astype(f32),
        ("L4_transport", "forwarded_bps"): sessions_last(v.forwarded_bps).astype(f32),
        ("L4_transport", "dropped_bps"): sessions_last(v.dropped_bps).astype(f32),
        ("messages", "values"): msg_values.astype(f32),
        ("messages", "valid"): msg_valid.astype(np.int8),
        ("messages", "age_steps"): msg_age.astype(f32),
    }


def build_views(v: ViewInputs, lay: Layout, bounds_low: np.ndarray, bounds_high: np.ndarray) -> list[dict]:
    """One observation dict per node (float32 arrays, inside the observation spaces)."""
    arrays = view_arrays(v, lay, bounds_low, bounds_high)
    # each field split into its per-node rows at once (``list`` of an array: the views ``arr[i]``)
    rows = [[(key, list(arrays[group, key])) for key in keys] for group, keys in VIEW_FIELDS]
    groups = [group for group, _ in VIEW_FIELDS]
    return [{group: {key: per_node[i] for key, per_node in fields} for group, fields in zip(groups, rows, strict=True)}
            for i in range(lay.num_nodes)]
