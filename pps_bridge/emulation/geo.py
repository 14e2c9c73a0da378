"""The flat-earth map between WGS84 latitude/longitude and the emulator's local ENU frame.

The local frame's origin (the EKF origin) is the vehicle's boot position, at ``origin_lat_deg`` /
``origin_lon_deg`` and ``origin_alt_m`` AMSL. A flat tangent plane is accurate to millimetres over a
field (the error grows with the square of the distance: ~1 cm at 10 km).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

EARTH_RADIUS_M = 6_378_137.0


@dataclass(frozen=True)
class GeoOrigin:
    """Where local (0, 0, 0) is on the globe."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def to_global(self, position_enu_m: np.ndarray) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt m AMSL) of a local ENU position."""
        east, north, up = (float(v) for v in position_enu_m)
        lat = self.lat_deg + math.degrees(north / EARTH_RADIUS_M)
        lon = self.lon_deg + math.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg))))
        return lat, lon, self.alt_m + up

    def to_local(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> np.ndarray:
        """Local ENU position (m) of a global position."""
        north = math.radians(lat_deg - self.lat_deg) * EARTH_RADIUS_M
        east = math.radians(lon_deg - self.lon_deg) * EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg))
        return np.array([east, north, alt_amsl_m - self.alt_m])
