"""Who is on the air in the FDM world, for B worlds.

A radio is on the air all period when it transmits on an active session's working path, or when it
holds queued bits of a session whose working path runs through it. A failed node never is. This is
the rule of the single world's `_with_traffic`, on (B, S, N) hop indices instead of traced paths.
"""

from __future__ import annotations

import numpy as np


def fdm_on_air_batched(hop_index: np.ndarray, destinations: np.ndarray, session_active: np.ndarray,
                       queues_bits: np.ndarray, failed: np.ndarray) -> np.ndarray:
    """(B, N) 1.0 where the radio is on the air this period, else 0.0.

    ``hop_index`` (B, S, N) from `hop_indices_batched`, ``session_active`` (B, S), ``queues_bits``
    (B, S, N), ``failed`` (B, N)."""
    n = hop_index.shape[-1]
    transmits = (hop_index >= 0) & (np.arange(n) != np.asarray(destinations)[:, None])  # path[:-1]
    on_route = (transmits & np.asarray(session_active, dtype=bool)[..., None]).any(axis=1)
    backlogged = (transmits & (np.asarray(queues_bits) > 0)).any(axis=1)
    return np.where((on_route | backlogged) & ~np.asarray(failed, dtype=bool), 1.0, 0.0)
