"""Session paths for B worlds: `swarm_env.network.routing.hop_indices` over (B, S, N) tables.

The single world follows each session's next hops node by node in Python. Here all (world, session)
walks advance one hop at a time as arrays, at most N hops each. A walk that meets "no next hop" or
revisits a node is broken, and its whole row stays −1, as `trace_path` rules.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from swarm_env.batched.flow import validate_batched_next_hop
from swarm_env.errors import SwarmEnvError, field_error
from swarm_env.network._checks import node_indices
from swarm_env.network.routing import NO_HOP


def hop_indices_batched(next_hop: ArrayLike, sources: ArrayLike, destinations: ArrayLike) -> np.ndarray:
    """(B, S, N) each node's position on each world's session path (source 0, destination the hop
    count), −1 off the path and on every node of a broken or looping route."""
    table = np.asarray(next_hop)
    if table.ndim != 3:
        raise field_error("next_hop.shape", table.shape, "(B, S, N) = (worlds, sessions, nodes)", SwarmEnvError)
    b_count, s_count, n = table.shape
    table = validate_batched_next_hop(table, table.shape)
    src = node_indices(sources, n, "sources")
    dst = node_indices(destinations, n, "destinations")
    for field, arr in (("sources", src), ("destinations", dst)):
        if arr.size != s_count:
            raise field_error(f"{field}.shape", arr.shape, f"({s_count},), one per session", SwarmEnvError)
    index = np.full((b_count, s_count, n), -1, dtype=np.int64)
    worlds, sessions = np.meshgrid(np.arange(b_count), np.arange(s_count), indexing="ij")
    node = np.broadcast_to(src, (b_count, s_count)).copy()
    index[worlds, sessions, node] = 0
    walking = node != dst  # (B, S): not yet arrived, not broken
    broken = np.zeros((b_count, s_count), dtype=bool)
    for hop in range(1, n):
        if not walking.any():
            break
        w, s = np.nonzero(walking)
        nxt = table[w, s, node[w, s]]
        dead = (nxt == NO_HOP) | (index[w, s, np.maximum(nxt, 0)] >= 0)  # no hop, or a revisit
        broken[w[dead], s[dead]] = True
        go = ~dead
        w, s, nxt = w[go], s[go], nxt[go]
        index[w, s, nxt] = hop
        node[w, s] = nxt
        walking[:] = False
        walking[w, s] = nxt != dst[s]
    index[broken | walking] = -1  # a walk still going after N − 1 hops has looped
    return index
