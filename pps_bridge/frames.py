"""Frames: the one place where the environment's world frame and MAVLink's LOCAL_NED meet.

* World (scenario) frame: x, y horizontal, z up, metres (what `swarm_env` and every policy use).
* A vehicle's local frame: MAVLink ``LOCAL_NED`` around the vehicle's home (its EKF origin):
  x north, y east, z down. We take world x as east and world y as north (ENU), so
  ``ned = (y, x, -z)`` and the inverse is the same swap.

A swarm-level origin (world coordinates of the swarm's reference point) plus a per-vehicle home
offset (world vector from that origin to the vehicle's home) map each vehicle's local NED into the
shared scenario frame: ``world = origin + home_offset + enu(ned)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from pps_bridge.errors import bridge_error


def enu_to_ned(vector_enu: ArrayLike) -> np.ndarray:
    """World/ENU (east, north, up) vector(s) → NED (north, east, down); works on (..., 3)."""
    v = np.asarray(vector_enu, dtype=float)
    if v.shape[-1:] != (3,):
        raise bridge_error("vector_enu", f"array of shape {v.shape}", "an array whose last axis has 3 entries")
    return np.stack((v[..., 1], v[..., 0], -v[..., 2]), axis=-1)


def ned_to_enu(vector_ned: ArrayLike) -> np.ndarray:
    """NED (north, east, down) vector(s) → world/ENU (east, north, up); the inverse of `enu_to_ned`."""
    v = np.asarray(vector_ned, dtype=float)
    if v.shape[-1:] != (3,):
        raise bridge_error("vector_ned", f"array of shape {v.shape}", "an array whose last axis has 3 entries")
    return np.stack((v[..., 1], v[..., 0], -v[..., 2]), axis=-1)


def _vec3(name: str, value: ArrayLike) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.isfinite(v).all():
        raise bridge_error(name, value, "3 finite numbers (metres)")
    return v


@dataclass(frozen=True, eq=False)
class VehicleFrame:
    """One vehicle's map between its LOCAL_NED frame and the shared world frame."""

    origin_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    home_offset_m: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin_m", _vec3("origin_m", self.origin_m))
        object.__setattr__(self, "home_offset_m", _vec3("home_offset_m", self.home_offset_m))

    @property
    def home_world_m(self) -> np.ndarray:
        return self.origin_m + self.home_offset_m

    def local_ned_to_world(self, position_ned_m: ArrayLike) -> np.ndarray:
        return self.home_world_m + ned_to_enu(position_ned_m)

    def world_to_local_ned(self, position_world_m: ArrayLike) -> np.ndarray:
        return enu_to_ned(np.asarray(position_world_m, dtype=float) - self.home_world_m)

    @staticmethod
    def velocity_ned_to_world(velocity_ned_mps: ArrayLike) -> np.ndarray:
        """Velocities only rotate (the frames share axes up to the ENU/NED swap)."""
        return ned_to_enu(velocity_ned_mps)

    @staticmethod
    def velocity_world_to_ned(velocity_world_mps: ArrayLike) -> np.ndarray:
        return enu_to_ned(velocity_world_mps)

    @classmethod
    def for_home(cls, home_world_m: ArrayLike, origin_m: ArrayLike = (0.0, 0.0, 0.0)) -> VehicleFrame:
        """The frame of a vehicle whose home (take-off point) is ``home_world_m`` in the world frame."""
        origin = _vec3("origin_m", origin_m)
        return cls(origin, _vec3("home_world_m", home_world_m) - origin)
