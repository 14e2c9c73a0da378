"""GMSK link goodput — the "truth" a link is scored on (MATH.md §1).

    R_b    = B / samples_per_symbol                      (250 kbit/s: one bit per symbol)
    Eb/N0  = SINR · B / R_b · 10^(−L_impl/10)            (L_impl: non-coherent demodulator loss)
    P_b    = Q(√(2a·Eb/N0)) = ½·erfc(√(a·Eb/N0))          (Murota–Hirade approximation)
    PER    = 1 − (1 − P_b)^(packet bits)
    goodput = R_b · (1 − PER)

Murota–Hirade coefficient a(BT) — the table we use (:data:`MUROTA_HIRADE_TABLE`):

    BT      a       source
    0.25    0.68    Murota & Hirade (1981), as quoted in Rappaport, *Wireless Communications*
    0.35    0.75    MATH.md §1, interpolated between the two published points (a project choice)
    ∞       0.85    MSK (Murota & Hirade / Rappaport)

a is interpolated piecewise-linearly in 1/BT (so BT → ∞ is the point 1/BT = 0); with this table
BT = 0.5 gives a ≈ 0.78 (≈ 0.4 dB worse than MSK). Below BT = 0.25 no published value is used: a is
held at 0.68, which is optimistic there. With the defaults (BT = 0.35, 3 dB loss, 1024-byte packets)
PER = 50/10/1 % at SINR = 9.73/10.71/11.69 dB (6.74/7.71/8.69 dB coherent, without the loss),
matching MATH.md; see :func:`sinr_for_packet_error_rate`. The band of exact evaluation is then
SINR ∈ (0.66 dB, 17.98 dB).

Speed: the curve is a cliff. :func:`goodput_band` returns the SINR interval outside which the
formula is *exactly* 0 or exactly R_b in float64, so :func:`gmsk_goodput_bps` evaluates the
special functions only for the (few) pairs inside it and is still exact to the formula.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import erfc, erfcinv

from swarm_env.radio.params import ChannelParams

MUROTA_HIRADE_TABLE: tuple[tuple[float, float], ...] = ((0.25, 0.68), (0.35, 0.75), (math.inf, 0.85))

# exp(x) is exactly 0.0 in float64 for x < −745.2 and exactly 1.0 for |x| < 1.1e-16; the band edges
# sit well beyond both, so the clipped values equal what the formula itself returns.
_LOG_SUCCESS_ZERO = -800.0
_LOG_SUCCESS_ONE = -1e-18


def murota_hirade_coefficient(bt: float) -> float:
    """a(BT) for P_b = Q(√(2a·Eb/N0)); see the table in the module docstring."""
    if not (bt > 0):
        raise ValueError(f"gmsk_bt must be > 0; got {bt}")
    inv_bt = 1.0 / bt
    inv_points = [1.0 / b for b, _ in MUROTA_HIRADE_TABLE]  # decreasing: 4, 2.857, 0
    coeffs = [a for _, a in MUROTA_HIRADE_TABLE]
    # np.interp needs increasing x and holds the end values outside the table
    return float(np.interp(inv_bt, inv_points[::-1], coeffs[::-1]))


def ebn0_from_sinr(sinr: ArrayLike, params: ChannelParams) -> np.ndarray:
    """Effective Eb/N0 (linear) after the implementation loss."""
    scale = params.bandwidth_hz / params.raw_bit_rate_bps * 10.0 ** (-params.implementation_loss_db / 10.0)
    return np.asarray(sinr, dtype=np.float64) * scale


def bit_error_probability(sinr: ArrayLike, params: ChannelParams) -> np.ndarray:
    """P_b = ½·erfc(√(a·Eb/N0))."""
    a = murota_hirade_coefficient(params.gmsk_bt)
    return 0.5 * erfc(np.sqrt(a * np.maximum(ebn0_from_sinr(sinr, params), 0.0)))


def packet_success_probability(sinr: ArrayLike, params: ChannelParams) -> np.ndarray:
    """1 − PER = (1 − P_b)^bits, computed as exp(bits·log1p(−P_b)) to keep tiny P_b exact."""
    return np.exp(params.packet_bits * np.log1p(-bit_error_probability(sinr, params)))


def packet_error_rate(sinr: ArrayLike, params: ChannelParams) -> np.ndarray:
    """PER = 1 − (1 − P_b)^bits."""
    return 1.0 - packet_success_probability(sinr, params)


def sinr_for_bit_error_probability(bit_error: ArrayLike, params: ChannelParams) -> np.ndarray:
    """Inverse of :func:`bit_error_probability` (closed form through erfcinv), linear SINR."""
    a = murota_hirade_coefficient(params.gmsk_bt)
    ebn0 = erfcinv(2.0 * np.asarray(bit_error, dtype=np.float64)) ** 2 / a
    return ebn0 / ebn0_from_sinr(1.0, params)


def sinr_for_packet_error_rate(per: ArrayLike, params: ChannelParams) -> np.ndarray:
    """Linear SINR at which the PER equals ``per`` (e.g. the 10 % threshold used by P2)."""
    per = np.asarray(per, dtype=np.float64)
    bit_error = -np.expm1(np.log1p(-per) / params.packet_bits)
    return sinr_for_bit_error_probability(bit_error, params)


@functools.lru_cache(maxsize=64)
def goodput_band(params: ChannelParams) -> tuple[float, float]:
    """(lo, hi) linear SINR: goodput is exactly 0.0 for SINR ≤ lo and exactly R_b for SINR ≥ hi."""
    bits = params.packet_bits
    pb_lo = -math.expm1(_LOG_SUCCESS_ZERO / bits)  # log1p(−pb)·bits = −800 ⇒ success = 0.0
    pb_hi = -math.expm1(_LOG_SUCCESS_ONE / bits)  # ⇒ success = 1.0
    lo, hi = sinr_for_bit_error_probability(np.array([pb_lo, pb_hi]), params)
    return float(lo), float(hi)


def gmsk_goodput_bps(
    sinr: ArrayLike, params: ChannelParams, out: np.ndarray | None = None, out_is_zero: bool = False
) -> np.ndarray:
    """Goodput R_b·(1 − PER) in bit/s, float64, the same shape as ``sinr``.

    Evaluates erfc/log1p/exp only inside :func:`goodput_band`; elsewhere assigns the value the
    formula gives there anyway (0 or R_b). ``out``: an optional C-contiguous float64 array; say
    ``out_is_zero`` when it is already zeroed (``np.zeros``: its untouched pages then stay free).
    """
    s = np.asarray(sinr, dtype=np.float64)
    if out is None:
        out = np.zeros(s.shape)
        out_is_zero = True
    elif out.shape != s.shape or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise ValueError("out must be a C-contiguous float64 array of the shape of sinr")
    flat_s = s.reshape(-1)
    flat_out = out.reshape(-1)
    lo, hi = goodput_band(params)
    rate = params.raw_bit_rate_bps
    above_lo = np.flatnonzero(flat_s > lo)
    if 4 * above_lo.size <= flat_s.size:
        # typical of a dense swarm: most pairs are far below the cliff; touch only the others
        if not out_is_zero:
            flat_out.fill(0.0)
        values = flat_s[above_lo]
        band = values < hi
        values[~band] = rate
        values[band] = rate * packet_success_probability(values[band], params)
        flat_out[above_lo] = values
    else:
        np.multiply(flat_s >= hi, rate, out=flat_out)
        band = np.flatnonzero((flat_s > lo) & (flat_s < hi))
        flat_out[band] = rate * packet_success_probability(flat_s[band], params)
    return out
