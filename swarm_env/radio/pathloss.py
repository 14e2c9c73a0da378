"""Log-distance path loss and its gradient (MATH.md §1).

    PL(d) = PL0 + 10·n·log10(max(d, d0)/d0) + A_att,   PL0 = 20·log10(4π·d0·f/c)

The model computes gains from *squared* distances, so the common open-sky case n = 2 needs no
logarithm at all: G = 10^(−(PL0 + A_att)/10) · d0² / max(d², d0²). Every path-loss number in the
project goes through :func:`distance_gain`; :func:`path_loss_db` is its dB view.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, DTypeLike

from swarm_env.radio.params import ChannelParams
from swarm_env.units import SPEED_OF_LIGHT_MPS


def reference_path_loss_db(params: ChannelParams) -> float:
    """Free-space loss at the reference distance d0 (≈ 40.05 dB at 1 m, 2.4 GHz)."""
    wavelength_m = SPEED_OF_LIGHT_MPS / params.carrier_hz
    return 20.0 * math.log10(4.0 * math.pi * params.reference_distance_m / wavelength_m)


def distance_independent_loss_db(params: ChannelParams) -> float:
    """The part of PL that does not depend on geometry: PL0 + A_att."""
    return reference_path_loss_db(params) + params.extra_attenuation_db


def squared_distance_m2(
    from_m: ArrayLike, to_m: ArrayLike, dtype: DTypeLike = np.float32, out: np.ndarray | None = None
) -> np.ndarray:
    """(R, N) squared distances between two point sets, per axis (no (R, N, 3) temporary).

    float32 is harmless here: positions within a few km keep ~1e-7 relative accuracy, far below
    any radio-model uncertainty, and it halves the memory traffic of the N² pipeline. ``out``: an
    optional (R, N) array of that dtype to write into. Leading axes (a batch of worlds: ``(..., R,
    3)`` and ``(..., N, 3)``) give ``(..., R, N)``, each element by the same operations.
    """
    a = np.asarray(from_m, dtype=dtype)
    b = np.asarray(to_m, dtype=dtype)
    if a.ndim < 2 or a.shape[-1] != 3 or b.ndim != a.ndim or b.shape[-1] != 3 or a.shape[:-2] != b.shape[:-2]:
        raise ValueError(f"positions must have shape (..., N, 3) with equal leading axes; got {a.shape} and {b.shape}")

    def difference(axis: int, into: np.ndarray | None) -> np.ndarray:
        if a.ndim == 2:
            return np.subtract.outer(a[:, axis], b[:, axis], out=into)
        return np.subtract(a[..., :, None, axis], b[..., None, :, axis], out=into)

    d2 = difference(0, out)
    np.multiply(d2, d2, out=d2)
    diff = np.empty_like(d2)
    for axis in (1, 2):
        difference(axis, diff)
        np.multiply(diff, diff, out=diff)
        d2 += diff
    return d2


def pairwise_squared_distance_m2(positions_m: ArrayLike, dtype: DTypeLike = np.float32) -> np.ndarray:
    """(N, N) squared distances between all nodes."""
    return squared_distance_m2(positions_m, positions_m, dtype)


def distance_gain(
    squared_distance_m2: ArrayLike, params: ChannelParams, scale: float = 1.0, overwrite_input: bool = False
) -> np.ndarray:
    """scale·(max(d, d0)/d0)^(−n) from squared distances d², in the input's float dtype.

    This is the only place the distance law is evaluated. n = 2 costs a max and a division, n = 4
    one multiplication more; other exponents use a power. ``overwrite_input`` reuses the d² buffer.
    """
    d2 = np.asarray(squared_distance_m2)
    if not np.issubdtype(d2.dtype, np.floating):
        d2 = d2.astype(np.float64)
        overwrite_input = True
    ftype = d2.dtype.type
    d0_sq = params.reference_distance_m**2
    if overwrite_input and d2.ndim:
        ratio = np.maximum(d2, ftype(d0_sq), out=d2)
    else:
        ratio = np.asarray(np.maximum(d2, ftype(d0_sq)))  # 0-d stays an array for out=
    n = params.path_loss_exponent
    if n == 2.0:
        return np.divide(ftype(scale * d0_sq), ratio, out=ratio)
    if n == 4.0:
        np.divide(ftype(d0_sq), ratio, out=ratio)
        np.multiply(ratio, ratio, out=ratio)
    elif n == 0.0:
        ratio.fill(1.0)
    else:
        if d0_sq != 1.0:
            ratio /= ftype(d0_sq)
        np.power(ratio, ftype(-0.5 * n), out=ratio)
    if scale != 1.0:
        ratio *= ftype(scale)
    return ratio


def path_loss_db(distance_m: ArrayLike, params: ChannelParams) -> np.ndarray:
    """Line-of-sight path loss in dB for distances of any shape (no obstacles, no shadowing)."""
    d = np.asarray(distance_m, dtype=np.float64)
    return distance_independent_loss_db(params) - 10.0 * np.log10(distance_gain(d * d, params))


def log_gain_gradient(positions_m: ArrayLike, params: ChannelParams) -> np.ndarray:
    """∇_{π_a} ln G(π_a, π_b) as an (N, N, 3) array: −n·(π_a − π_b)/d² for d > d0, else 0.

    Obstacles, shadowing and fading are piecewise constant in the positions, so they add nothing.
    The gradient with respect to the *receiver* position π_b is ``-out[a, b]`` (ln G depends on
    π_a − π_b only), i.e. ``out[b, a]``.
    """
    pos = np.asarray(positions_m, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"positions_m must have shape (N, 3); got {pos.shape}")
    diff = pos[:, None, :] - pos[None, :, :]
    d2 = np.einsum("abk,abk->ab", diff, diff)
    outside = d2 > params.reference_distance_m**2
    scale = np.zeros_like(d2)
    np.divide(-params.path_loss_exponent, d2, out=scale, where=outside)
    diff *= scale[:, :, None]
    return diff
