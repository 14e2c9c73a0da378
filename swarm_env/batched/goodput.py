"""The FDM world's link goodputs for B worlds: what the data plane uses on the routes' links.

In the FDM world every radio with traffic is on the air all period. Each route link's goodput is then
the GMSK goodput at its SINR, with the co-band and adjacent-band transmitters that are on the air.
This is `swarm_env.radio.collisions.expected_link_goodput_bps` at 0/1 activity, where it enumerates
no state. Off the routes, the radio model's goodput matrix stands. Failed nodes neither send nor
receive.

Every world's route links are gathered into one (ΣL, N) block of interference terms, with the single
formula's operations in its order: the same leak × gain × power products, and the same row sums
over N. Fractional activities (random access) enumerate a per-world number of interferer states, so
they are refused here by name.
"""

from __future__ import annotations

import numpy as np

from swarm_env.errors import SwarmEnvError, field_error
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
    return np.stack((keys // (n * n), (keys // n) % n, keys % n), axis=1)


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
    zeta = channel_leakage_matrix(params.num_channels, params.adjacent_channel_leakage)
    chan = np.asarray(channel, dtype=np.int64)
    power = np.asarray(tx_power_w, dtype=np.float64)
    leak = zeta[chan[w], chan[w, tx][:, None]]  # (L, N): ζ(c_j, c_tx) in the link's world
    into_rx = np.ascontiguousarray(np.asarray(gain)[w, :, rx], dtype=np.float64)
    terms = leak * into_rx * power[w]
    rows = np.arange(links.shape[0])
    terms[rows, tx] = 0.0
    terms[rows, rx] = 0.0
    weighted = terms * act[w]
    interference = noise_w + weighted.sum(axis=1)  # no enumerated state: every interferer at its on/off power
    signal = np.asarray(gain)[w, tx, rx].astype(np.float64) * power[w, tx]
    expected = gmsk_goodput_bps(signal / interference, params)
    expected[dead_nodes[w, tx] | dead_nodes[w, rx]] = 0.0
    out[w, tx, rx] = expected
    return out
