"""The FDM channel plan: which sub-channel each transmitter uses (MATH.md §1).

Link (path[h], path[h+1]) of a session is hop h; its transmitter uses sub-channel h mod K, so the hops
of one path are orthogonal (for paths up to K hops) while different sessions share channels. A node
on several sessions' paths has one radio and takes the channel of the first session (lowest index)
that it forwards for; nodes on no path use channel 0.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from swarm_env.network.routing import hop_indices


def fdm_channels(next_hop: ArrayLike, sources: ArrayLike, destinations: ArrayLike, num_channels: int) -> np.ndarray:
    """(N,) int sub-channel of every node under the hop-index-mod-K plan."""
    table = np.asarray(next_hop)
    n = table.shape[1]
    channel = np.zeros(n, dtype=np.int64)
    if num_channels == 1:
        return channel
    hops = hop_indices(table, sources, destinations)
    assigned = np.zeros(n, dtype=bool)
    for s in range(hops.shape[0]):
        on = (hops[s] >= 0) & ~assigned
        channel[on] = hops[s][on] % num_channels
        assigned |= on
    return channel
