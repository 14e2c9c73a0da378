"""SwarmControl's MAC-layer step: which sub-band a transmitter asks for (directive layer ``mac``).

A band is a discrete variable, so, like the next hop, it is chosen by comparing the node's
linearized Lagrangian over the choices instead of by a gradient step (MATH.md §4's power update uses
the same prices). For transmitter i at power p_i, with receivers k (its next hops) and band f:

    value(f) = Σ_k ψ_ik · ln( G_ik·p_i / I_k(f) )  −  Σ_{l heard, tx(l) ≠ i} ψ_l · ln( (I_l + Δ_l(f)) / I_l )

    Δ_l(f) = (ζ(f, f_l) − ζ(f_i, f_l)) · G_{i, rx(l)} · p_i

* I_k(f): what k receives on band f (noise included) as k published it (``received`` of its
  message), less i's own contribution where i is on the air near f now; on the current band the
  SINR k fed back replaces the estimate (the published powers cover only what k hears);
* ψ_ik: the power weight k publishes for the link i → k; ψ_l and the interference price m_l = ψ_l/I_l
  of every link l its neighbors receive (their in-link slots), with its band f_l: the harm is the
  exact change of that link's ψ_l·ln SINR_l, not its linearization m_l·ζ·G·p_i (which, for an
  interferer that would multiply I_l, overstates the harm by orders of magnitude and drowns the
  node's own SINR);
* a band on which another transmitter already sends into one of i's receivers is ruled out (the
  channel plan would move i off it anyway).

Bands are ranked first by the links predicted to decode: +1 where every own link decodes (SINR ≥
the 1 % packet-error SINR), −1 for each link of a neighbor that decodes now and that i's extra
interference on f would push past the room its receiver publishes (T_l: what one more interferer
may add before l's packets fail) — so a node never buys its own link with a neighbor's — then by
the value. The node switches only in its own phase of a
``BAND_HOLD_STEPS`` cycle (so neighbors do not all move at once) and only to a band whose value is
at least the equivalent of ``BAND_SWITCH_DB`` of own SINR better, or that makes an undecodable own
link decodable.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

BAND_HOLD_STEPS = 3
BAND_SWITCH_DB = 1.0
DECODE_PER = 0.01


@dataclass(frozen=True)
class BandChoice:
    """The band the node asks for, and the values behind it (for logs and tests)."""

    band: int
    values: tuple[float, ...]
    scores: tuple[float, ...]
    switched: bool


def band_values(
    *,
    power_w: float,
    current_band: int,
    receivers: Sequence[int],
    gain_to: Mapping[int, float],
    received_w: Mapping[int, np.ndarray],
    own_weight: Mapping[int, float],
    other_links: Sequence[tuple[int, int, float, float, float]],
    busy: Mapping[int, set[int]],
    zeta: np.ndarray,
    noise_w: float,
    decode_sinr: float,
    measured_sinr: Mapping[int, float] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per band: (value, links decoding — own +1, neighbors' broken −1 each —, allowed) as in the
    module docstring.

    ``other_links``: (receiver, band, m_l, T_l, ψ_l) of the links other transmitters send to i's
    neighbors (T_l ≤ 0: the link does not decode now, nothing to break);
    ``busy``: receiver -> the bands its other in-links use; ``measured_sinr``: receiver -> the SINR
    it fed back for the link on the current band, which replaces the estimate there (the published
    powers only cover the transmitters the receiver hears).
    """
    k_count = zeta.shape[0]
    value = np.zeros(k_count)
    decodes = np.ones(k_count, dtype=bool)
    allowed = np.ones(k_count, dtype=bool)
    for k in receivers:
        g = float(gain_to.get(k, 0.0))
        heard = received_w.get(k)
        if g <= 0.0 or heard is None:
            continue
        signal = g * power_w
        for f in range(k_count):
            own = zeta[current_band, f] * signal
            interference = max(float(heard[f]) - own, noise_w)
            sinr = signal / interference
            if f == current_band and measured_sinr is not None and k in measured_sinr:
                sinr = float(measured_sinr[k])
            value[f] += float(own_weight.get(k, 0.0)) * math.log(max(sinr, 1e-300))
            decodes[f] &= sinr >= decode_sinr
        for f in busy.get(k, set()):
            if 0 <= f < k_count:
                allowed[f] = False
    score = decodes.astype(float)
    for rx, band_l, price, room, psi in other_links:
        g = float(gain_to.get(rx, 0.0))
        if g <= 0.0 or not 0 <= band_l < k_count:
            continue
        extra = (zeta[:, band_l] - zeta[current_band, band_l]) * g * power_w  # beyond what i adds now
        if price > 0.0 and psi > 0.0:
            interference = psi / price
            value -= psi * np.log(np.maximum(interference + extra, noise_w) / interference)
        if room > 0.0:
            score -= (extra > room).astype(float)
    return value, score, allowed


def choose_band(current_band: int, value: np.ndarray, score: np.ndarray, allowed: np.ndarray,
                own_weight_total: float, in_phase: bool) -> BandChoice:
    """Apply the switching rule of the module docstring to the per-band values and decoding scores."""
    candidates = [f for f in range(len(value)) if allowed[f]] or [current_band]
    best = max(candidates, key=lambda f: (float(score[f]), float(value[f])))
    margin = max(own_weight_total, 0.0) * BAND_SWITCH_DB * math.log(10.0) / 10.0
    better = score[best] > score[current_band] or (
        score[best] == score[current_band] and value[best] > value[current_band] + margin)
    switch = in_phase and best != current_band and (better or not allowed[current_band])
    return BandChoice(band=best if switch else current_band, values=tuple(float(v) for v in value),
                      scores=tuple(float(d) for d in score), switched=switch)


__all__ = ["BAND_HOLD_STEPS", "BAND_SWITCH_DB", "BandChoice", "band_values", "choose_band"]
