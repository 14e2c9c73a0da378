"""The data plane's link goodputs for B worlds: the FDM world's, and random access's expectation.

In the FDM world every radio with traffic is on the air all period. Each route link's goodput is then
the GMSK goodput at its SINR, with the co-band and adjacent-band transmitters that are on the air.
This is `swarm_env.radio.collisions.expected_link_goodput_bps` at 0/1 activity, where it enumerates
no state. Off the routes, the radio model's goodput matrix stands. Failed nodes neither send nor
receive.

Every world's route links are gathered into one (ΣL, N) block of interference terms, with the single
formula's operations in its order: the same leak × gain × power products, and the same row sums
over N. Fractional activities (random access) enumerate a per-world number of interferer states, so
`fdm_link_goodput_batched` refuses them by name; `RandomAccessGoodput` computes them, world by world
choosing the enumeration depth the single world chooses (`enumeration_depth`, none where every radio
is on or off), on the rows of `expected_goodput_rows`.
"""

from __future__ import annotations

import numpy as np

from swarm_env.errors import SwarmEnvError, field_error
from swarm_env.network.flow import MIN_LINK_RATE_BPS
from swarm_env.network.routing import routable_mask
from swarm_env.radio.collisions import DEFAULT_MAX_ENUMERATED, enumeration_depth, expected_goodput_rows
from swarm_env.radio.gmsk import gmsk_goodput_bps
from swarm_env.radio.params import ChannelParams
from swarm_env.radio.sinr import channel_leakage_matrix


def route_links_batched(next_hop: np.ndarray, hop_index: np.ndarray, destinations: np.ndarray) -> np.ndarray:
    """(L, 3) rows (world, transmitter, receiver): each world's route links, unique and sorted by
    (world, transmitter, receiver), as the single world's sorted set of path links."""
    n = next_hop.shape[-1]
    on_path = (hop_index >= 0) & (np.arange(n) != destinations[:, None])
    w, _, i = np.nonzero(on_path)
    k = next_hop[on_path]
    keys = np.unique((w * n + i) * n + k)
    return _keys_to_links(keys, n)


def _keys_to_links(keys: np.ndarray, n: int) -> np.ndarray:
    return np.stack((keys // (n * n), (keys // n) % n, keys % n), axis=1).astype(np.int64).reshape(-1, 3)


def served_links_batched(next_hop: np.ndarray, hop_index: np.ndarray, destinations: np.ndarray,
                         queues_bits: np.ndarray) -> np.ndarray:
    """(L, 3) (world, transmitter, receiver), sorted: random access's served links, the routes' links
    and the links of queues held off the working paths that can still reach their destination (the
    single world's `_served_links`)."""
    b_count, s_count, n = next_hop.shape
    on_path = (hop_index >= 0) & (np.arange(n) != destinations[:, None])
    w, _, i = np.nonzero(on_path)
    route_keys = (w * n + i) * n + next_hop[on_path]
    routable = routable_mask(next_hop.reshape(b_count * s_count, n), np.tile(destinations, b_count))
    held = routable.reshape(next_hop.shape) & (queues_bits > 0) & (next_hop >= 0)
    hw, _, hi = np.nonzero(held)
    held_keys = (hw * n + hi) * n + next_hop[held]
    return _keys_to_links(np.unique(np.concatenate((route_keys, held_keys))), n)


def link_terms_batched(gain: np.ndarray, tx_power_w: np.ndarray, channel: np.ndarray, links: np.ndarray,
                       params: ChannelParams) -> tuple[np.ndarray, np.ndarray]:
    """((L, N) interference each node of the link's world puts on it while on the air, (L,) signal):
    `link_interference_terms_w` and `link_signal_w` on rows (world, transmitter, receiver)."""
    w, tx, rx = links[:, 0], links[:, 1], links[:, 2]
    zeta = channel_leakage_matrix(params.num_channels, params.adjacent_channel_leakage)
    chan = np.asarray(channel, dtype=np.int64)
    power = np.asarray(tx_power_w, dtype=np.float64)
    leak = zeta[chan[w], chan[w, tx][:, None]]  # (L, N): ζ(c_j, c_tx) in the link's world
    into_rx = np.ascontiguousarray(np.asarray(gain)[w, :, rx], dtype=np.float64)
    terms = leak * into_rx * power[w]
    rows = np.arange(links.shape[0])
    terms[rows, tx] = 0.0
    terms[rows, rx] = 0.0
    signal = np.asarray(gain)[w, tx, rx].astype(np.float64) * power[w, tx]
    return terms, signal


class RandomAccessGoodput:
    """One period's goodput plan for B random-access worlds, as the single world's `_GoodputPlan`: the
    served links, their interference terms and signals, worked out once per radio evaluation; each
    `evaluate` then rewrites those links of one (B, N, N) matrix at the given airtimes, and records
    each transmitter's collision measure (kept over interference-free goodput)."""

    def __init__(self, goodput_bps: np.ndarray, gain: np.ndarray, tx_power_w: np.ndarray, channel: np.ndarray,
                 links: np.ndarray, failed: np.ndarray, noise_w: float, params: ChannelParams,
                 max_enumerated: int = DEFAULT_MAX_ENUMERATED) -> None:
        dead_nodes = np.asarray(failed, dtype=bool)
        self.num_worlds, self.num_nodes = dead_nodes.shape
        n = self.num_nodes
        self.goodput = np.where(dead_nodes[:, :, None] | dead_nodes[:, None, :], 0.0,
                                np.asarray(goodput_bps, dtype=float))
        self.links = links
        self.noise_w = noise_w
        self.params = params
        self.depth = enumeration_depth(n, max_enumerated)
        w, tx, rx = links[:, 0], links[:, 1], links[:, 2]
        self.terms, self.signal = link_terms_batched(gain, tx_power_w, channel, links, params)
        self.dead = dead_nodes[w, tx] | dead_nodes[w, rx]
        self._sender = w * n + tx  # (L,) flat (world, transmitter)
        power = np.asarray(tx_power_w, dtype=np.float64)
        alone = gmsk_goodput_bps(np.asarray(gain)[w, tx, rx].astype(float) * power[w, tx] / noise_w, params)
        size = self.num_worlds * n
        self.possible = np.bincount(self._sender, weights=alone, minlength=size).reshape(self.num_worlds, n)
        self.sends = np.bincount(self._sender, minlength=size).reshape(self.num_worlds, n) > 0
        self.collision_success = np.ones((self.num_worlds, n))

    def evaluate(self, activity: np.ndarray, worlds: np.ndarray | None = None) -> np.ndarray:
        """The (B, N, N) goodput matrix (the plan's own, rewritten) with ``activity`` (B, N) on the air,
        for every world or only the listed ``worlds`` (the others' links and measures stay)."""
        if not self.links.shape[0]:
            return self.goodput
        act = np.clip(np.asarray(activity, dtype=np.float64), 0.0, 1.0)
        if self.params.interferers == "all":
            act = np.ones_like(act)
        chosen = np.ones(self.num_worlds, dtype=bool)
        if worlds is not None:
            chosen[:] = False
            chosen[np.asarray(worlds, dtype=np.int64)] = True
        w, tx, rx = self.links[:, 0], self.links[:, 1], self.links[:, 2]
        on_or_off = np.all((act == 0.0) | (act == 1.0), axis=1)  # the single world's test, per world
        expected = np.zeros(self.links.shape[0])
        for depth, group in ((0, chosen & on_or_off), (self.depth, chosen & ~on_or_off)):
            rows = np.flatnonzero(group[w])
            if rows.size:
                expected[rows] = expected_goodput_rows(self.terms[rows], self.signal[rows], act[w[rows]],
                                                       self.noise_w, self.params, depth)
        expected[self.dead] = 0.0
        rows = np.flatnonzero(chosen[w])
        self.goodput[w[rows], tx[rows], rx[rows]] = expected[rows]
        # a link below the data plane's cut-off carries nothing: none of its attempts count as kept
        kept = np.bincount(self._sender, weights=np.where(expected >= MIN_LINK_RATE_BPS, expected, 0.0),
                           minlength=self.num_worlds * self.num_nodes).reshape(self.num_worlds, -1)
        success = np.where(self.possible >= MIN_LINK_RATE_BPS, kept / np.maximum(self.possible, 1e-300),
                           np.where(self.sends, 0.0, 1.0))
        self.collision_success[chosen] = success[chosen]
        return self.goodput


def fdm_link_goodput_batched(
    goodput_bps: np.ndarray,
    gain: np.ndarray,
    tx_power_w: np.ndarray,
    on_air: np.ndarray,
    channel: np.ndarray,
    links: np.ndarray,
    failed: np.ndarray,
    noise_w: float,
    params: ChannelParams,
) -> np.ndarray:
    """(B, N, N) the data plane's goodput matrix: the radio's ``goodput_bps`` with failed rows and
    columns zeroed, and every route link in ``links`` (`route_links_batched`) at its goodput with the
    0/1 ``on_air`` radios (B, N) on the air."""
    act = np.asarray(on_air, dtype=np.float64)
    if not np.all((act == 0.0) | (act == 1.0)):
        raise field_error("on_air", "fractional airtimes", "0 or 1 per radio (the FDM world)", SwarmEnvError)
    if params.interferers == "all":
        act = np.ones_like(act)
    dead_nodes = np.asarray(failed, dtype=bool)
    out = np.where(dead_nodes[:, :, None] | dead_nodes[:, None, :], 0.0, np.asarray(goodput_bps, dtype=float))
    if links.shape[0] == 0:
        return out
    w, tx, rx = links[:, 0], links[:, 1], links[:, 2]
    terms, signal = link_terms_batched(gain, tx_power_w, channel, links, params)
    weighted = terms * act[w]
    interference = noise_w + weighted.sum(axis=1)  # no enumerated state: every interferer at its on/off power
    expected = gmsk_goodput_bps(signal / interference, params)
    expected[dead_nodes[w, tx] | dead_nodes[w, rx]] = 0.0
    out[w, tx, rx] = expected
    return out
