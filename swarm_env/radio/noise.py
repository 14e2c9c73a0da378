"""Receiver noise: N = −174 dBm/Hz + 10·log10(B) + NF, plus a scenario's background interference.

(B = 500 kHz, NF = 8 dB ⇒ −109.0 dBm.) The background term models emitters outside the simulated
swarm; it is added in watts, so it is a floor that no power choice of the swarm can change.
"""

from __future__ import annotations

import math

from swarm_env.radio.params import ChannelParams
from swarm_env.units import THERMAL_NOISE_DBM_PER_HZ, dbm_to_w


def thermal_noise_dbm(params: ChannelParams) -> float:
    """kTB·NF in dBm over the channel bandwidth."""
    return THERMAL_NOISE_DBM_PER_HZ + 10.0 * math.log10(params.bandwidth_hz) + params.noise_figure_db


def thermal_noise_w(params: ChannelParams) -> float:
    """Thermal noise in watts (≈ 1.26e-14 W for the defaults)."""
    return float(dbm_to_w(thermal_noise_dbm(params)))


def background_interference_w(params: ChannelParams) -> float:
    """External interference in watts; 0 when the scenario states none."""
    bg = params.background_interference_dbm
    return 0.0 if bg is None else float(dbm_to_w(bg))


def noise_w(params: ChannelParams) -> float:
    """The effective noise every receiver sees: thermal + background, in watts."""
    return thermal_noise_w(params) + background_interference_w(params)
