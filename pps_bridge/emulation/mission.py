"""The MAVLink mission protocol on the vehicle side, for mission_type MISSION and FENCE.

Upload: the ground sends MISSION_COUNT; the vehicle asks for each item with MISSION_REQUEST_INT
(re-asking after `REQUEST_RETRY_S` of wall time, up to `REQUEST_RETRIES` times), checks it, and
ends with MISSION_ACK (ACCEPTED, or the first error: the plan on board stays as it was). A count of
0, or MISSION_CLEAR_ALL, clears the plan. Download: MISSION_REQUEST_LIST → MISSION_COUNT, then each
MISSION_REQUEST_INT (or MISSION_REQUEST) → MISSION_ITEM_INT (or MISSION_ITEM). Rally points
(mission_type RALLY) are not kept: their download is empty and their upload UNSUPPORTED.

ArduPilot keeps the home position as mission item 0: its downloads always start with home, its
uploads' item 0 is replaced by home, and its missions fly from item 1.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from pps_bridge.emulation.fence import FENCE_COMMANDS, check_fence_items

M = mavlink2
MAX_ITEMS = 500
REQUEST_RETRY_S = 1.5
REQUEST_RETRIES = 5
GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_INT,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
RELATIVE_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
# mission items the vehicle flies (see `pps_bridge.emulation.navigation`)
POSITION_COMMANDS = (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND,
                     M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_LOITER_UNLIM)
MISSION_COMMANDS = (*POSITION_COMMANDS, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_NAV_DELAY,
                    M.MAV_CMD_DO_CHANGE_SPEED)
KEPT_TYPES = (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE)


@dataclass(frozen=True)
class MissionItem:
    """One stored item, as MISSION_ITEM_INT carries it (x, y: degrees * 1e7 in global frames)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = M.MAV_MISSION_TYPE_MISSION

    @property
    def lat_deg(self) -> float:
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        return self.y / 1e7

    @classmethod
    def from_message(cls, msg) -> MissionItem:
        """From MISSION_ITEM_INT, or MISSION_ITEM (float degrees in global frames)."""
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM":
            scale = 1e7 if msg.frame in GLOBAL_FRAMES else 1.0
            if not (math.isfinite(x) and math.isfinite(y)):
                raise ValueError("x, y not finite")
            x, y = round(x * scale), round(y * scale)
        return cls(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1, msg.param2,
                   msg.param3, msg.param4, int(x), int(y), float(msg.z), getattr(msg, "mission_type", 0))


def check_mission_item(item: MissionItem, ceiling_m: float) -> int:
    """MAV_MISSION_ACCEPTED or the MAV_MISSION_RESULT refusing a mission item the vehicle cannot fly."""
    if item.command not in MISSION_COMMANDS:
        return M.MAV_MISSION_UNSUPPORTED
    if item.command in POSITION_COMMANDS:
        if item.frame not in GLOBAL_FRAMES:
            return M.MAV_MISSION_UNSUPPORTED_FRAME
        if not -90.0 <= item.lat_deg <= 90.0:
            return M.MAV_MISSION_INVALID_PARAM5_X
        if not -180.0 <= item.lon_deg <= 180.0:
            return M.MAV_MISSION_INVALID_PARAM6_Y
        if not math.isfinite(item.z) or (item.frame in RELATIVE_FRAMES and not -1.0 < item.z <= ceiling_m):
            return M.MAV_MISSION_INVALID_PARAM7
    if item.command in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_DELAY) and not (
            math.isnan(item.param1) or 0.0 <= item.param1 <= 86_400.0):
        return M.MAV_MISSION_INVALID_PARAM1  # hold / loiter / delay time, s
    if item.command == M.MAV_CMD_NAV_WAYPOINT and not (math.isnan(item.param2) or 0.0 <= item.param2 <= 1000.0):
        return M.MAV_MISSION_INVALID_PARAM2  # acceptance radius, m
    if item.command == M.MAV_CMD_DO_CHANGE_SPEED and not (math.isfinite(item.param2) and item.param2 >= -2.0):
        return M.MAV_MISSION_INVALID_PARAM2  # speed, m/s (-1, -2: no change)
    return M.MAV_MISSION_ACCEPTED


def check_fence_item(item: MissionItem) -> int:
    if item.command not in FENCE_COMMANDS:
        return M.MAV_MISSION_UNSUPPORTED
    if item.frame not in GLOBAL_FRAMES:
        return M.MAV_MISSION_UNSUPPORTED_FRAME
    if not (-90.0 <= item.lat_deg <= 90.0 and -180.0 <= item.lon_deg <= 180.0):
        return M.MAV_MISSION_INVALID_PARAM5_X
    return M.MAV_MISSION_ACCEPTED


@dataclass
class _Upload:
    mission_type: int
    count: int
    partner: tuple[int, int]
    items: list[MissionItem]
    asked_wall_s: float
    retries: int = 0


class MissionProtocol:
    """The plans on board (``plans[mission_type]``) and the transfers that change or read them.

    ``send(msg)`` sends a message; ``on_change(mission_type)`` runs after a plan was replaced or
    cleared; ``home_item()`` (ArduPilot) gives the home position as item 0; ``statustext(text)``
    reports a refusal to the operator.
    """

    def __init__(self, send: Callable, *, ceiling_m: float, on_change: Callable[[int], None],
                 home_item: Callable[[], MissionItem] | None = None,
                 statustext: Callable[[str], None] | None = None) -> None:
        self.send = send
        self.ceiling_m = ceiling_m
        self.on_change = on_change
        self.home_item = home_item
        self.statustext = statustext or (lambda _text: None)
        self.plans: dict[int, list[MissionItem]] = {t: [] for t in KEPT_TYPES}
        self.plan_ids: dict[int, int] = dict.fromkeys(KEPT_TYPES, 0)
        self.upload: _Upload | None = None
        self._last_ack: tuple[int, int, int, tuple[int, int]] | None = None  # (type, count, result, partner)

    # --- what the vehicle flies ------------------------------------------------------------
    def items(self, mission_type: int = M.MAV_MISSION_TYPE_MISSION) -> list[MissionItem]:
        """The stored items as a download would show them (ArduPilot: home first)."""
        items = self.plans.get(mission_type, [])
        if self.home_item is not None and mission_type == M.MAV_MISSION_TYPE_MISSION:
            return [self.home_item(), *items[1:]]
        return list(items)

    # --- messages ----------------------------------------------------------------------------
    def handle(self, msg) -> bool:
        """Handle a mission-protocol message; False if ``msg`` is not one."""
        kind = msg.get_type()
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = getattr(msg, "mission_type", M.MAV_MISSION_TYPE_MISSION)
        if kind == "MISSION_COUNT":
            self._start_upload(mission_type, msg.count, partner)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._take_item(msg, partner)
        elif kind == "MISSION_REQUEST_LIST":
            count = len(self.items(mission_type)) if mission_type in KEPT_TYPES else 0
            self.send(M.MAVLink_mission_count_message(*partner, count, mission_type))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._send_item(mission_type, msg.seq, partner, as_int=kind == "MISSION_REQUEST_INT")
        elif kind == "MISSION_CLEAR_ALL":
            types = KEPT_TYPES if mission_type == M.MAV_MISSION_TYPE_ALL else (mission_type,)
            if all(t in KEPT_TYPES or t == M.MAV_MISSION_TYPE_RALLY for t in types):
                for t in types:
                    if t in KEPT_TYPES:
                        self._commit(t, [])
                self._ack(partner, mission_type, M.MAV_MISSION_ACCEPTED)
            else:
                self._ack(partner, mission_type, M.MAV_MISSION_UNSUPPORTED)
        elif kind == "MISSION_ACK":
            pass  # the end of a download: nothing to do
        else:
            return False
        return True

    def poll(self, now_wall_s: float | None = None) -> None:
        """Re-ask for an item that did not come; give the upload up after `REQUEST_RETRIES`."""
        up = self.upload
        if up is None:
            return
        now = time.monotonic() if now_wall_s is None else now_wall_s
        if now - up.asked_wall_s < REQUEST_RETRY_S:
            return
        if up.retries >= REQUEST_RETRIES:
            self.upload = None
            self._ack(up.partner, up.mission_type, M.MAV_MISSION_OPERATION_CANCELLED)
            self.statustext("Mission upload timed out")
            return
        up.retries += 1
        self._request(up, now)

    # --- upload ------------------------------------------------------------------------------
    def _start_upload(self, mission_type: int, count: int, partner: tuple[int, int]) -> None:
        if mission_type not in KEPT_TYPES:
            self._ack(partner, mission_type, M.MAV_MISSION_UNSUPPORTED)
            return
        if count > MAX_ITEMS:
            self._ack(partner, mission_type, M.MAV_MISSION_NO_SPACE)
            return
        if count == 0:
            self.upload = None
            self._commit(mission_type, [])
            self._ack(partner, mission_type, M.MAV_MISSION_ACCEPTED)
            return
        self.upload = _Upload(mission_type, count, partner, [], time.monotonic())
        self._request(self.upload, time.monotonic())

    def _request(self, up: _Upload, now: float) -> None:
        up.asked_wall_s = now
        self.send(M.MAVLink_mission_request_int_message(*up.partner, len(up.items), up.mission_type))

    def _take_item(self, msg, partner: tuple[int, int]) -> None:
        up = self.upload
        mission_type = getattr(msg, "mission_type", M.MAV_MISSION_TYPE_MISSION)
        if up is None or up.partner != partner or up.mission_type != mission_type:
            last = self._last_ack
            if last is not None and last[:2] == (mission_type, msg.seq + 1) and last[3] == partner:
                self._ack(partner, mission_type, last[2])  # our final ack was lost: say it again
            return
        if msg.seq != len(up.items):  # a duplicate or one out of order: ask for the one we need
            self._request(up, time.monotonic())
            return
        try:
            item = MissionItem.from_message(msg)
        except (ValueError, OverflowError):
            self._fail(up, M.MAV_MISSION_INVALID)
            return
        if mission_type == M.MAV_MISSION_TYPE_FENCE:
            result = check_fence_item(item)
        elif self.home_item is not None and item.seq == 0:
            result = M.MAV_MISSION_ACCEPTED  # ArduPilot: item 0 is home, whatever was sent
        else:
            result = check_mission_item(item, self.ceiling_m)
        if result != M.MAV_MISSION_ACCEPTED:
            self._fail(up, result, f"item {item.seq} (command {item.command})")
            return
        up.items.append(item)
        up.retries = 0
        if len(up.items) < up.count:
            self._request(up, time.monotonic())
            return
        self.upload = None
        if mission_type == M.MAV_MISSION_TYPE_FENCE:
            problem = check_fence_items(up.items)
            if problem is not None:
                self.statustext(f"Fence rejected: {problem}")
                self._ack(partner, mission_type, M.MAV_MISSION_INVALID, count=up.count)
                return
        self._commit(mission_type, up.items)
        self._ack(partner, mission_type, M.MAV_MISSION_ACCEPTED, count=up.count)

    def _fail(self, up: _Upload, result: int, what: str = "item") -> None:
        self.upload = None
        name = M.enums["MAV_MISSION_RESULT"][result].name if result in M.enums["MAV_MISSION_RESULT"] else result
        self.statustext(f"Upload rejected: {what}: {name}")
        self._ack(up.partner, up.mission_type, result, count=up.count)

    def _commit(self, mission_type: int, items: list[MissionItem]) -> None:
        self.plans[mission_type] = [replace(it, seq=i) for i, it in enumerate(items)]
        self.plan_ids[mission_type] = (self.plan_ids[mission_type] + 1) & 0x7FFFFFFF
        self.on_change(mission_type)

    def _ack(self, partner: tuple[int, int], mission_type: int, result: int, *, count: int = 0) -> None:
        self._last_ack = (mission_type, count, result, partner)
        self.send(M.MAVLink_mission_ack_message(*partner, result, mission_type))

    # --- download ----------------------------------------------------------------------------
    def _send_item(self, mission_type: int, seq: int, partner: tuple[int, int], *, as_int: bool) -> None:
        items = self.items(mission_type) if mission_type in KEPT_TYPES else []
        if not 0 <= seq < len(items):
            self._ack(partner, mission_type, M.MAV_MISSION_INVALID_SEQUENCE)
            return
        it = items[seq]
        if as_int:
            self.send(M.MAVLink_mission_item_int_message(
                *partner, seq, it.frame, it.command, it.current, it.autocontinue, it.param1, it.param2, it.param3,
                it.param4, it.x, it.y, it.z, mission_type))
        else:
            scale = 1e-7 if it.frame in GLOBAL_FRAMES else 1.0
            self.send(M.MAVLink_mission_item_message(
                *partner, seq, it.frame, it.command, it.current, it.autocontinue, it.param1, it.param2, it.param3,
                it.param4, it.x * scale, it.y * scale, it.z, mission_type))
