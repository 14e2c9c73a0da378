"""Radio range: who can hear whom at full power, the one rule the env and the optimizers share."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from swarm_env.radio.params import NEIGHBOR_SNR_DB


def in_radio_range(gain: ArrayLike, p_max_w: ArrayLike, noise_w: float, snr_db: float = NEIGHBOR_SNR_DB) -> np.ndarray:
    """(N, N) bool: [i, k] when k hears i at i's full power, without interference, with SNR ≥ ``snr_db``.

    Leading axes on ``gain`` (a batch of worlds, (..., N, N)) broadcast against the (N,) powers."""
    g = np.asarray(gain)  # float32 gains widen exactly in the float64 product, with no float64 copy first
    if not np.issubdtype(g.dtype, np.floating):
        g = g.astype(float)
    reach = g * np.asarray(p_max_w, dtype=float)[:, None] / noise_w >= 10.0 ** (snr_db / 10.0)
    nodes = np.arange(reach.shape[-1])
    reach[..., nodes, nodes] = False
    return reach
