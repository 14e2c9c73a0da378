"""Transmit power (dBm at the antenna port) ↔ an SDR's TX gain setting (dB), per radio.

An SDR's output power is not its gain setting: each radio has a measured curve (power at the
port for each gain, at the operating frequency). `TxGainCalibration` interpolates such a table
linearly, both ways, and clips to the measured range (asking for more power than the radio makes
gives its maximum gain, and `power_dbm_for_gain` then tells what it really transmits).

Default (``B205MINI_2_4GHZ``): the B205mini class of radio (AD9364 front end) at 2.4 GHz, gain
0–89.75 dB, about 1 dB of output per dB of gain over most of the range, from ≈ −70 dBm at gain 0
to ≈ +10 dBm near full gain, compressing in the top few dB. These are typical bench figures for
that class of radio, NOT a calibration of any unit: measure yours (a power meter or a calibrated
receiver at the mission frequency) and pass your own table.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pps_bridge.errors import bridge_error


@dataclass(frozen=True)
class TxGainCalibration:
    """A monotone table of (TX gain dB, output power dBm) points for one radio."""

    gain_db: tuple[float, ...]
    power_dbm: tuple[float, ...]
    name: str = "custom"

    def __post_init__(self) -> None:
        g = np.asarray(self.gain_db, dtype=float)
        p = np.asarray(self.power_dbm, dtype=float)
        if g.ndim != 1 or g.shape != p.shape or g.size < 2:
            raise bridge_error("calibration", f"{g.size} gains and {p.size} powers",
                               "equal-length tables of at least 2 points")
        if not (np.isfinite(g).all() and np.isfinite(p).all()):
            raise bridge_error("calibration", "NaN or inf", "finite gains (dB) and powers (dBm)")
        if not (np.diff(g) > 0).all() or not (np.diff(p) > 0).all():
            raise bridge_error("calibration", "a non-monotone table", "strictly increasing gain and power")

    @property
    def power_range_dbm(self) -> tuple[float, float]:
        return float(self.power_dbm[0]), float(self.power_dbm[-1])

    def gain_for_power_dbm(self, power_dbm: float) -> float:
        """The TX gain setting that gives ``power_dbm`` (clipped to what the radio can make)."""
        if not np.isfinite(power_dbm):
            raise bridge_error("power_dbm", power_dbm, "a finite number (dBm)")
        return float(np.interp(power_dbm, self.power_dbm, self.gain_db))

    def power_dbm_for_gain(self, gain_db: float) -> float:
        """The output power at TX gain ``gain_db``."""
        if not np.isfinite(gain_db):
            raise bridge_error("gain_db", gain_db, "a finite number (dB)")
        return float(np.interp(gain_db, self.gain_db, self.power_dbm))

    @classmethod
    def from_points(cls, points: Sequence[tuple[float, float]], name: str = "custom") -> TxGainCalibration:
        """From ``[(gain_db, power_dbm), ...]`` (sorted by gain)."""
        pts = sorted((float(g), float(p)) for g, p in points)
        return cls(tuple(g for g, _ in pts), tuple(p for _, p in pts), name)


B205MINI_2_4GHZ = TxGainCalibration(
    gain_db=(0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 85.0, 89.75),
    power_dbm=(-70.0, -60.0, -50.0, -40.0, -30.0, -20.0, -10.0, 0.0, 7.5, 9.5, 10.0),
    name="B205mini-class @ 2.4 GHz (typical, uncalibrated)",
)
