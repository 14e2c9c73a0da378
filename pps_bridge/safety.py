"""Safety rules applied on the node, before anything leaves it.

* `SetpointGuard`: every setpoint is checked against the geofence (a world-frame box) and the
  speed limit before the motion driver sends it: positions are clipped into the fence, velocities
  are capped in norm and any component pushing out of the fence at its wall is zeroed.
* `Watchdog`: which failsafe applies now: lost vehicle heartbeat, lost peers or a stale solution →
  hold position; still unresolved after ``land_after_s`` → land.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from pps_bridge.errors import bridge_error

SAFE_OK, SAFE_HOLD, SAFE_LAND = "ok", "hold", "land"


@dataclass(frozen=True, eq=False)
class SetpointGuard:
    """Geofence box (world frame, metres) and a speed limit (m/s)."""

    fence_min_m: np.ndarray
    fence_max_m: np.ndarray
    max_speed_mps: float

    def __post_init__(self) -> None:
        lo = np.asarray(self.fence_min_m, dtype=float)
        hi = np.asarray(self.fence_max_m, dtype=float)
        if lo.shape != (3,) or hi.shape != (3,) or not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise bridge_error("geofence", (lo.tolist(), hi.tolist()), "two finite 3-vectors (min, max) in metres")
        if not (hi > lo).all():
            raise bridge_error("geofence max", hi.tolist(), f"> min {lo.tolist()} on every axis")
        if not (math.isfinite(self.max_speed_mps) and self.max_speed_mps > 0):
            raise bridge_error("max_speed_mps", self.max_speed_mps, "a finite number > 0")
        object.__setattr__(self, "fence_min_m", lo)
        object.__setattr__(self, "fence_max_m", hi)

    def position(self, target_m: ArrayLike) -> np.ndarray:
        t = np.asarray(target_m, dtype=float)
        if t.shape != (3,) or not np.isfinite(t).all():
            raise bridge_error("position setpoint", t.tolist(), "3 finite numbers (metres, world frame)")
        return np.clip(t, self.fence_min_m, self.fence_max_m)

    def velocity(self, velocity_mps: ArrayLike, position_m: ArrayLike | None = None) -> np.ndarray:
        v = np.asarray(velocity_mps, dtype=float)
        if v.shape != (3,) or not np.isfinite(v).all():
            raise bridge_error("velocity setpoint", v.tolist(), "3 finite numbers (m/s, world frame)")
        norm = float(np.linalg.norm(v))
        if norm > self.max_speed_mps:
            v = v * (self.max_speed_mps / norm)
        if position_m is not None:
            p = np.asarray(position_m, dtype=float)
            v = np.where((p >= self.fence_max_m) & (v > 0), 0.0, v)
            v = np.where((p <= self.fence_min_m) & (v < 0), 0.0, v)
        return v


@dataclass
class Watchdog:
    """Decide ok / hold / land from the ages of the vehicle heartbeat, peers and the solution."""

    heartbeat_timeout_s: float = 3.0
    peer_timeout_s: float = 5.0
    solution_timeout_s: float = 3.0
    land_after_s: float = 10.0
    require_peers: bool = True
    _trouble_since_s: float | None = field(default=None, repr=False)
    reason: str = ""

    def check(self, now_s: float, heartbeat_age_s: float, peer_age_s: float, solution_age_s: float) -> str:
        reasons = []
        if heartbeat_age_s > self.heartbeat_timeout_s:
            reasons.append("vehicle heartbeat lost")
        if self.require_peers and peer_age_s > self.peer_timeout_s:
            reasons.append("peers lost")
        if solution_age_s > self.solution_timeout_s:
            reasons.append("solution stale")
        if not reasons:
            self._trouble_since_s = None
            self.reason = ""
            return SAFE_OK
        self.reason = ", ".join(reasons)
        if self._trouble_since_s is None:
            self._trouble_since_s = now_s
        return SAFE_LAND if now_s - self._trouble_since_s >= self.land_after_s else SAFE_HOLD


def keep_separation(target_m: ArrayLike, neighbors_m: ArrayLike, min_separation_m: float,
                    passes: int = 3) -> np.ndarray:
    """Move a position target out of every neighbor's ``min_separation_m`` ball (world frame).

    Neighbors' positions come from their beacons (LUT_L3). The emulated autopilots, like real ones,
    know nothing of other vehicles, so the node keeps the separation the environment's flight
    safety filter enforces; a target that coincides with a neighbor is pushed along +x.
    """
    t = np.array(target_m, dtype=float)
    nbs = np.asarray(neighbors_m, dtype=float).reshape(-1, 3)
    if min_separation_m <= 0 or nbs.size == 0:
        return t
    for _ in range(passes):
        moved = False
        for nb in nbs:
            d = t - nb
            dist = float(np.linalg.norm(d))
            if dist < min_separation_m:
                direction = d / dist if dist > 1e-9 else np.array([1.0, 0.0, 0.0])
                t = nb + direction * min_separation_m * 1.001
                moved = True
        if not moved:
            break
    return t
