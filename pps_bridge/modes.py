"""Flight modes of the two autopilot personalities, as their HEARTBEAT ``custom_mode`` encodes them.

PX4 (``px4_custom_mode.h``; the same table as pymavlink's ``mavutil.px4_map``): ``custom_mode =
main_mode << 16 | sub_mode << 24``; main modes MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4, ACRO 5,
OFFBOARD 6, STABILIZED 7; AUTO sub-modes READY 1, TAKEOFF 2, LOITER 3 (Hold), MISSION 4, RTL 5,
LAND 6. ArduCopter (``mavutil.mode_mapping_acm``): STABILIZE 0, ALT_HOLD 2, AUTO 3, GUIDED 4,
LOITER 5, RTL 6, LAND 9, POSHOLD 16, BRAKE 17.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from pps_bridge.errors import bridge_error

PERSONALITIES = ("px4", "ardupilot")

PX4_MAIN = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6, "STABILIZED": 7}
PX4_AUTO_SUB = {"READY": 1, "TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6}

# name → (main, sub)
PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "ACRO": (5, 0), "OFFBOARD": (6, 0), "STABILIZED": (7, 0),
    "TAKEOFF": (4, 2), "LOITER": (4, 3), "MISSION": (4, 4), "RTL": (4, 5), "LAND": (4, 6), "READY": (4, 1),
}

ARDUCOPTER_MODES: dict[str, int] = {
    "STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "CIRCLE": 7,
    "LAND": 9, "POSHOLD": 16, "BRAKE": 17,
}

# the modes each personality's driver uses for: hold position, land, external control
HOLD_MODE = {"px4": "LOITER", "ardupilot": "LOITER"}
LAND_MODE = {"px4": "LAND", "ardupilot": "LAND"}
EXTERNAL_MODE = {"px4": "OFFBOARD", "ardupilot": "GUIDED"}


def check_personality(personality: str) -> str:
    if personality not in PERSONALITIES:
        raise bridge_error("personality", personality, PERSONALITIES)
    return personality


def px4_custom_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


def px4_split(custom_mode: int) -> tuple[int, int]:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def custom_mode_of(personality: str, name: str) -> int:
    """The HEARTBEAT ``custom_mode`` of mode ``name``."""
    if check_personality(personality) == "px4":
        if name not in PX4_MODES:
            raise bridge_error("mode", name, sorted(PX4_MODES))
        return px4_custom_mode(*PX4_MODES[name])
    if name not in ARDUCOPTER_MODES:
        raise bridge_error("mode", name, sorted(ARDUCOPTER_MODES))
    return ARDUCOPTER_MODES[name]


def mode_name(personality: str, custom_mode: int) -> str:
    """Mode name of a HEARTBEAT ``custom_mode`` ("UNKNOWN(n)" when the personality has no such mode)."""
    if check_personality(personality) == "px4":
        main, sub = px4_split(custom_mode)
        for name, (m, s) in PX4_MODES.items():
            if m == main and (s == sub or main != PX4_MAIN["AUTO"]):
                return name
        return f"UNKNOWN({custom_mode})"
    for name, number in ARDUCOPTER_MODES.items():
        if number == custom_mode:
            return name
    return f"UNKNOWN({custom_mode})"


def set_mode_params(personality: str, name: str) -> tuple[float, float, float]:
    """MAV_CMD_DO_SET_MODE params 1–3: base mode (custom enabled), custom main mode, custom sub mode."""
    base = float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    if check_personality(personality) == "px4":
        if name not in PX4_MODES:
            raise bridge_error("mode", name, sorted(PX4_MODES))
        main, sub = PX4_MODES[name]
        return base, float(main), float(sub)
    return base, float(custom_mode_of(personality, name)), 0.0


def autopilot_type(personality: str) -> int:
    if check_personality(personality) == "px4":
        return mavlink2.MAV_AUTOPILOT_PX4
    return mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA


def personality_of_autopilot(autopilot: int) -> str | None:
    if autopilot == mavlink2.MAV_AUTOPILOT_PX4:
        return "px4"
    if autopilot == mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return "ardupilot"
    return None
