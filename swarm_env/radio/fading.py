"""Random channel terms: frozen log-normal shadowing and per-evaluation Rician fading.

Both are *reciprocal* (symmetric in the node pair): the channel from i to k and from k to i is the
same propagation path, so a scenario's shadowing map does not depend on who transmits. Draws come
from a caller-supplied ``np.random.Generator`` so that runs are reproducible from one seed.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import DTypeLike


def _symmetric_from_upper(num_nodes: int, upper_values: np.ndarray, dtype: DTypeLike) -> np.ndarray:
    out = np.zeros((num_nodes, num_nodes), dtype=dtype)
    rows, cols = np.triu_indices(num_nodes, k=1)
    out[rows, cols] = upper_values
    out[cols, rows] = upper_values
    return out


def draw_shadowing_db(num_nodes: int, sigma_db: float, rng: np.random.Generator) -> np.ndarray:
    """(N, N) symmetric shadowing X ~ N(0, σ²) in dB, zero on the diagonal.

    Drawn once per run (at reset) and then frozen: shadowing models the static clutter between two
    places, which does not change while the nodes hover. With σ = 0 nothing is drawn, so turning
    shadowing off leaves the generator's stream untouched.
    """
    if num_nodes < 0:
        raise ValueError(f"num_nodes must be >= 0; got {num_nodes}")
    if sigma_db < 0:
        raise ValueError(f"sigma_db must be >= 0; got {sigma_db}")
    if sigma_db == 0.0:
        return np.zeros((num_nodes, num_nodes))
    count = num_nodes * (num_nodes - 1) // 2
    return _symmetric_from_upper(num_nodes, sigma_db * rng.standard_normal(count), np.float64)


def draw_rician_power_gain(
    num_nodes: int, k_factor_db: float, rng: np.random.Generator, dtype: DTypeLike = np.float32
) -> np.ndarray:
    """(N, N) symmetric Rician power gains |h|² with E|h|² = 1, ones on the diagonal.

    h = √(K/(K+1)) + √(1/(K+1))·w with w ~ CN(0, 1): a fixed line-of-sight ray plus diffuse
    scattering, K being the LOS-to-scatter power ratio. Unit mean keeps the path-loss calibration.
    """
    if num_nodes < 0:
        raise ValueError(f"num_nodes must be >= 0; got {num_nodes}")
    k_lin = 10.0 ** (k_factor_db / 10.0)
    los = np.sqrt(k_lin / (k_lin + 1.0))
    scatter = np.sqrt(1.0 / (2.0 * (k_lin + 1.0)))  # per real dimension
    count = num_nodes * (num_nodes - 1) // 2
    w = rng.standard_normal((2, count))
    power = (los + scatter * w[0]) ** 2 + (scatter * w[1]) ** 2
    out = _symmetric_from_upper(num_nodes, power, dtype)
    np.fill_diagonal(out, 1.0)
    return out
