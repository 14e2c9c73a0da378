"""What the autonomous modes fly: return to launch, and a mission item by item.

Both run in the vehicle's time (each flight step calls ``step``), so they fly the same in lockstep.
They steer the vehicle through a small `Pilot` interface: ``fly_to`` a point, ``begin_takeoff``,
``start_landing``.

RTL (PX4 RTL_RETURN_ALT / ArduCopter RTL_ALT): climb straight up to the return altitude (a vehicle
already higher keeps its altitude), fly to above home, land there; the vehicle disarms by itself
after landing. PX4's descent to RTL_DESCEND_ALT and ArduCopter's RTL_LOIT_TIME are not modelled.

Missions: NAV_WAYPOINT (hold param1 s, acceptance radius param2 m or the autopilot's default),
NAV_TAKEOFF, NAV_LAND, NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_RETURN_TO_LAUNCH, NAV_DELAY and
DO_CHANGE_SPEED. Latitude and longitude both 0 mean "here". Each reached item is reported
(MISSION_ITEM_REACHED) and the current one announced (MISSION_CURRENT); after the last item the
vehicle holds where it is, still in the mission mode.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from pps_bridge.emulation.geo import GeoOrigin
from pps_bridge.emulation.mission import RELATIVE_FRAMES, MissionItem

M = mavlink2
ALTITUDE_REACHED_M = 0.3
VERTICAL_ACCEPTANCE_M = 0.8  # PX4's NAV_MC_ALT_RAD
HOME_REACHED_M = 0.3


class Pilot(Protocol):
    """The vehicle as the navigators steer it."""

    position_m: np.ndarray
    home_m: np.ndarray
    landed: bool
    landing: bool
    cruise_speed_mps: float
    geo: GeoOrigin

    def now_s(self) -> float: ...
    def fly_to(self, goal_m: np.ndarray, speed_mps: float | None = None) -> None: ...
    def begin_takeoff(self, altitude_m: float) -> bool: ...
    def start_landing(self) -> None: ...
    def statustext(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None: ...


def horizontal_distance(a: np.ndarray, b: np.ndarray) -> float:
    return math.hypot(float(a[0] - b[0]), float(a[1] - b[1]))


class ReturnToLaunch:
    """Climb, return, land (see the module docstring). ``step`` returns True once landed."""

    def __init__(self, return_altitude_m: float) -> None:
        self.return_altitude_m = float(return_altitude_m)
        self.phase = "start"
        self._climb_point: np.ndarray | None = None
        self._cruise_alt_m = self.return_altitude_m

    def step(self, v: Pilot) -> bool:
        if v.landed:
            self.phase = "landed"
            return True
        if self.phase == "start":
            self._climb_point = np.array([v.position_m[0], v.position_m[1], self.return_altitude_m])
            self._cruise_alt_m = max(self.return_altitude_m, float(v.position_m[2]))
            self.phase = "climb"
            v.statustext(f"RTL: climbing to {self._cruise_alt_m:.1f} m, then home")
        if self.phase == "climb":
            if v.position_m[2] >= self._cruise_alt_m - ALTITUDE_REACHED_M:
                self.phase = "return"
            else:
                v.fly_to(self._climb_point)
                return False
        if self.phase == "return":
            goal = np.array([v.home_m[0], v.home_m[1], self._cruise_alt_m])
            if horizontal_distance(v.position_m, goal) <= HOME_REACHED_M:
                self.phase = "land"
                v.statustext("RTL: landing at home")
                v.start_landing()
            else:
                v.fly_to(goal)
            return False
        if self.phase == "land" and not v.landing:
            v.start_landing()
        return False


class MissionRunner:
    """Flies a stored mission from ``first_seq``; ``on_reached(seq)`` and ``on_current(seq)`` report
    progress. ``state``: "active" or "complete"."""

    def __init__(self, items: Sequence[MissionItem], first_seq: int, *, default_acceptance_m: Callable[[], float],
                 on_reached: Callable[[int], None], on_current: Callable[[int], None]) -> None:
        self.items = list(items)
        self.default_acceptance_m = default_acceptance_m
        self.on_reached, self.on_current = on_reached, on_current
        self.current = max(0, min(first_seq, len(self.items)))
        self.state = "active" if self.current < len(self.items) else "complete"
        self._phase = "start"
        self._goal: np.ndarray | None = None
        self._until_s = math.inf
        self._rtl: ReturnToLaunch | None = None

    def set_current(self, seq: int) -> None:
        self.current = seq
        self._phase = "start"
        self.state = "active" if seq < len(self.items) else "complete"
        self.on_current(seq)

    def restart_item(self) -> None:
        """Fly the current item again from its start (after a pause: the mode was left and re-entered)."""
        self._phase = "start"

    def step(self, v: Pilot) -> None:
        while self.state == "active":
            item = self.items[self.current]
            if not self._fly(item, v):
                return
            if item.command != M.MAV_CMD_DO_CHANGE_SPEED:
                self.on_reached(item.seq)
            self.current += 1
            self._phase = "start"
            if self.current >= len(self.items):
                self.state = "complete"
                v.statustext("Mission finished")
                if not v.landed:
                    v.fly_to(v.position_m.copy())
            self.on_current(min(self.current, len(self.items) - 1))

    # --- one item ----------------------------------------------------------------------------
    def _target(self, item: MissionItem, v: Pilot) -> np.ndarray:
        if item.x == 0 and item.y == 0:
            east, north = float(v.position_m[0]), float(v.position_m[1])
        else:
            east, north, _ = v.geo.to_local(item.lat_deg, item.lon_deg, 0.0)
        up = float(item.z) + float(v.home_m[2]) if item.frame in RELATIVE_FRAMES else float(item.z) - v.geo.alt_m
        return np.array([east, north, max(0.0, up)])

    def _arrived(self, item: MissionItem, v: Pilot) -> bool:
        radius = item.param2 if item.command == M.MAV_CMD_NAV_WAYPOINT and item.param2 > 0 else \
            self.default_acceptance_m()
        return (horizontal_distance(v.position_m, self._goal) <= radius
                and abs(float(v.position_m[2] - self._goal[2])) <= VERTICAL_ACCEPTANCE_M)

    def _fly(self, item: MissionItem, v: Pilot) -> bool:
        """Fly ``item`` one step; True when it is done."""
        cmd, now = item.command, v.now_s()
        if cmd == M.MAV_CMD_DO_CHANGE_SPEED:
            if item.param2 > 0:
                v.cruise_speed_mps = float(item.param2)
            return True
        if self._phase == "start":
            self._goal = self._target(item, v) if cmd != M.MAV_CMD_NAV_DELAY else v.position_m.copy()
            self._phase = "go"
            self._rtl = ReturnToLaunch(float(v.position_m[2])) if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH else None
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._rtl.step(v)
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            if v.landed:
                v.begin_takeoff(float(self._goal[2]))
                return False
            v.fly_to(self._goal)
            return abs(float(v.position_m[2] - self._goal[2])) <= ALTITUDE_REACHED_M
        if v.landed:
            return cmd == M.MAV_CMD_NAV_LAND and self._phase == "landing"
        if cmd == M.MAV_CMD_NAV_LAND:
            if self._phase == "go":
                above = np.array([self._goal[0], self._goal[1], v.position_m[2]])
                if horizontal_distance(v.position_m, above) <= HOME_REACHED_M:
                    self._phase = "landing"
                    v.start_landing()
                else:
                    v.fly_to(above)
            return False
        if cmd == M.MAV_CMD_NAV_DELAY:
            if self._phase == "go":
                self._phase, self._until_s = "hold", now + max(0.0, _finite(item.param1))
            v.fly_to(self._goal)
            return now >= self._until_s
        # waypoint, loiter time, loiter unlimited: go there, then hold
        v.fly_to(self._goal)
        if self._phase == "go" and self._arrived(item, v):
            self._phase = "hold"
            self._until_s = math.inf if cmd == M.MAV_CMD_NAV_LOITER_UNLIM else now + max(0.0, _finite(item.param1))
        return self._phase == "hold" and now >= self._until_s


def _finite(v: float) -> float:
    return v if math.isfinite(v) else 0.0
