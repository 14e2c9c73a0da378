"""The optimizers' smooth link model: c = W·log2(1 + SINR/Γ), capped at the raw bit rate R_b.

W is ``capacity_bandwidth_hz`` (250 kHz, the WNOS precedent). The gap Γ is fitted by least squares
to the GMSK goodput curve (:mod:`swarm_env.radio.gmsk`) over an SINR grid, so that optimizing the
model steers towards links that score well on the truth. The fit cannot be tight — goodput is a
cliff, the model a smooth ramp — so :class:`GapFit` carries its error for tests and docs to state.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, DTypeLike
from scipy.optimize import minimize_scalar

from swarm_env.radio.gmsk import gmsk_goodput_bps
from swarm_env.radio.params import ChannelParams


def shannon_capacity_bps(
    sinr: ArrayLike,
    gap_linear: float,
    params: ChannelParams,
    dtype: DTypeLike = np.float64,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """min(W·log2(1 + SINR/Γ), R_b) in bit/s.

    ``dtype=np.float32`` halves the cost of the logarithm over N² pairs; its error is at most
    ~W·2⁻²⁴/ln 2 ≈ 0.02 bit/s absolute plus 1e-7 relative — harmless for a rate model. ``out``: an
    optional array of that dtype and the shape of ``sinr``.
    """
    s = np.asarray(sinr)
    if out is None:
        out = np.empty(s.shape, dtype=dtype)
    np.multiply(s, 1.0 / gap_linear, out=out, casting="same_kind")
    out += 1.0
    np.log2(out, out=out)
    out *= params.capacity_bandwidth_hz
    return np.minimum(out, params.raw_bit_rate_bps, out=out)


def capacity_sinr_derivative(sinr: ArrayLike, gap_linear: float, params: ChannelParams) -> np.ndarray:
    """dc/dSINR = W / (ln 2 · (Γ + SINR)) where the cap is not active, 0 where it is."""
    s = np.asarray(sinr, dtype=np.float64)
    capped = s >= gap_linear * (2.0 ** (params.raw_bit_rate_bps / params.capacity_bandwidth_hz) - 1.0)
    return np.where(capped, 0.0, params.capacity_bandwidth_hz / (math.log(2.0) * (gap_linear + s)))


@dataclass(frozen=True)
class GapFit:
    """A fitted gap and how far the capped log model stays from GMSK goodput on the grid."""

    gap_linear: float
    gap_db: float
    rms_error_bps: float
    max_error_bps: float
    sinr_db_min: float
    sinr_db_max: float
    step_db: float


def _capacity_error_bps(gap_db: float, sinr: np.ndarray, goodput: np.ndarray, params: ChannelParams) -> np.ndarray:
    return shannon_capacity_bps(sinr, 10.0 ** (gap_db / 10.0), params) - goodput


@functools.lru_cache(maxsize=64)
def fit_gap(
    params: ChannelParams, sinr_db_min: float = -5.0, sinr_db_max: float = 25.0, step_db: float = 0.01
) -> GapFit:
    """Least-squares Γ over a uniform-in-dB SINR grid (default −5 … 25 dB, 0.01 dB steps).

    The grid spans the GMSK cliff with margin on both sides; a scan over Γ in 0.05 dB steps finds
    the basin and a bounded scalar search refines it. Cached per (params, grid).
    """
    if not (sinr_db_max > sinr_db_min and step_db > 0):
        raise ValueError("fit_gap needs sinr_db_max > sinr_db_min and step_db > 0")
    grid_db = np.arange(sinr_db_min, sinr_db_max + 0.5 * step_db, step_db)
    sinr = 10.0 ** (grid_db / 10.0)
    goodput = gmsk_goodput_bps(sinr, params)

    def sse(gap_db: float) -> float:
        err = _capacity_error_bps(gap_db, sinr, goodput, params)
        return float(err @ err)

    scan_db = np.arange(-20.0, 40.0, 0.05)
    best = scan_db[int(np.argmin([sse(g) for g in scan_db]))]
    result = minimize_scalar(sse, bounds=(best - 0.05, best + 0.05), method="bounded", options={"xatol": 1e-6})
    gap_db = float(result.x) if result.fun <= sse(best) else float(best)
    err = _capacity_error_bps(gap_db, sinr, goodput, params)
    return GapFit(
        gap_linear=10.0 ** (gap_db / 10.0),
        gap_db=gap_db,
        rms_error_bps=float(np.sqrt(np.mean(err * err))),
        max_error_bps=float(np.max(np.abs(err))),
        sinr_db_min=float(sinr_db_min),
        sinr_db_max=float(sinr_db_max),
        step_db=float(step_db),
    )


def capacity_bps(sinr: ArrayLike, params: ChannelParams, dtype: DTypeLike = np.float64) -> np.ndarray:
    """The model capacity with the fitted gap of ``params`` (see :func:`fit_gap`)."""
    return shannon_capacity_bps(sinr, fit_gap(params).gap_linear, params, dtype=dtype)
