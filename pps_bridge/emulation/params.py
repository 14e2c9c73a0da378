"""The emulator's parameters: the autopilot's own names for what it emulates, each with its range.

A PARAM_SET outside a parameter's range (or not finite, or of a read-only one) is refused: the
vehicle answers with PARAM_VALUE holding the value it keeps, as PX4 and ArduPilot do, so a ground
station sees at once that the set did not take. Every value travels as MAV_PARAM_TYPE_REAL32.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its default, the closed range [low, high] (or the values it may take) and units."""

    default: float
    low: float = -math.inf
    high: float = math.inf
    choices: tuple[float, ...] | None = None
    read_only: bool = False
    integer: bool = False
    units: str = ""

    def allows(self, value: float) -> bool:
        if self.read_only or not math.isfinite(value):
            return False
        if self.integer and value != round(value):
            return False
        if self.choices is not None:
            return value in self.choices
        return self.low <= value <= self.high

    def allowed_text(self) -> str:
        if self.read_only:
            return "read-only"
        if self.choices is not None:
            return "one of " + ", ".join(f"{c:g}" for c in self.choices)
        return f"[{self.low:g}, {self.high:g}]{' ' + self.units if self.units else ''}"


class ParameterTable:
    """Named values with their specs, in a fixed order (PARAM_VALUE's ``param_index``)."""

    def __init__(self, specs: dict[str, ParamSpec], overrides: dict[str, float] | None = None) -> None:
        self.specs = dict(specs)
        self.values = {name: float(spec.default) for name, spec in self.specs.items()}
        for name, value in (overrides or {}).items():
            self.values[name] = float(value)
        self.names = list(self.specs)

    def __contains__(self, name: object) -> bool:
        return name in self.values

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def __iter__(self) -> Iterable[str]:
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def get(self, name: str, default: float | None = None) -> float | None:
        return self.values.get(name, default)

    def set(self, name: str, value: float) -> bool:
        """Set from a ground station: False (value kept) when out of range, read-only or unknown."""
        spec = self.specs.get(name)
        if spec is None or not spec.allows(float(value)):
            return False
        self.values[name] = float(value)
        return True

    def put(self, name: str, value: float) -> None:
        """Set from inside the vehicle (read-outs such as a counter), bypassing the range check."""
        self.values[name] = float(value)


# the datalink-loss actions by name, as each autopilot's parameter encodes them
PX4_DLL_ACTIONS = {"off": 0.0, "hold": 1.0, "rtl": 2.0, "land": 3.0}  # NAV_DLL_ACT
ARDUPILOT_GCS_ACTIONS = {"off": 0.0, "rtl": 1.0, "land": 5.0}  # FS_GCS_ENABLE (1: always RTL, 5: always land)
DATALINK_TIMEOUT_RANGE_S = {"px4": (5.0, 300.0), "ardupilot": (2.0, 120.0)}  # COM_DL_LOSS_T, FS_GCS_TIMEOUT
DEFAULT_DATALINK_TIMEOUT_S = {"px4": 10.0, "ardupilot": 5.0}


def px4_specs(*, offboard_loss_s: float, max_speed_mps: float, disarm_after_s: float, ceiling_m: float,
              rtl_altitude_m: float, speed: float, datalink_loss_s: float = 10.0,
              datalink_action: str = "off") -> dict[str, ParamSpec]:
    """PX4's names and ranges (PX4 parameter reference) for what the emulator does."""
    low, high = DATALINK_TIMEOUT_RANGE_S["px4"]
    return {
        "COM_OF_LOSS_T": ParamSpec(offboard_loss_s, 0.0, 60.0, units="s"),
        "COM_DL_LOSS_T": ParamSpec(datalink_loss_s, low, high, integer=True, units="s"),
        "NAV_DLL_ACT": ParamSpec(PX4_DLL_ACTIONS[datalink_action], choices=tuple(PX4_DLL_ACTIONS.values()),
                                 integer=True),  # disabled, hold, return, land
        "MIS_TAKEOFF_ALT": ParamSpec(2.5, 0.0, ceiling_m, units="m"),
        "MPC_XY_VEL_MAX": ParamSpec(max_speed_mps, 0.0, 20.0, units="m/s"),
        "MPC_XY_CRUISE": ParamSpec(max_speed_mps, 0.0, 20.0, units="m/s"),
        "COM_DISARM_LAND": ParamSpec(disarm_after_s, -1.0, 20.0, units="s (-1: never)"),
        "RTL_RETURN_ALT": ParamSpec(rtl_altitude_m, 0.0, ceiling_m, units="m"),
        "NAV_ACC_RAD": ParamSpec(10.0, 0.05, 200.0, units="m"),
        "GF_ACTION": ParamSpec(2.0, choices=(0.0, 1.0, 2.0, 3.0, 5.0), integer=True),  # none, warn, hold, RTL, land
        "COM_RC_OVERRIDE": ParamSpec(1.0, 0.0, 3.0, integer=True),  # bit 0: sticks take auto modes, bit 1: offboard
        "COM_RC_STICK_OV": ParamSpec(30.0, 5.0, 80.0, units="%"),
        **sim_specs(speed),
    }


def ardupilot_specs(*, guided_timeout_s: float, max_speed_mps: float, disarm_after_s: float, ceiling_m: float,
                    rtl_altitude_m: float, speed: float, datalink_loss_s: float = 5.0,
                    datalink_action: str = "off") -> dict[str, ParamSpec]:
    """ArduCopter's names and ranges (Copter parameter list) for what the emulator does."""
    low, high = DATALINK_TIMEOUT_RANGE_S["ardupilot"]
    return {
        "GUID_TIMEOUT": ParamSpec(guided_timeout_s, 0.1, 5.0, units="s"),
        "FS_GCS_ENABLE": ParamSpec(ARDUPILOT_GCS_ACTIONS[datalink_action],
                                   choices=tuple(ARDUPILOT_GCS_ACTIONS.values()), integer=True),  # off, RTL, land
        "FS_GCS_TIMEOUT": ParamSpec(datalink_loss_s, low, high, units="s"),
        "PILOT_TKOFF_ALT": ParamSpec(0.0, 0.0, 1000.0, units="cm"),
        "WPNAV_SPEED": ParamSpec(100.0 * max_speed_mps, 10.0, 2000.0, units="cm/s"),
        "WPNAV_RADIUS": ParamSpec(200.0, 5.0, 1000.0, units="cm"),
        "DISARM_DELAY": ParamSpec(disarm_after_s, 0.0, 127.0, units="s (0: never)"),
        "RTL_ALT": ParamSpec(100.0 * rtl_altitude_m, 200.0, 100.0 * ceiling_m, units="cm"),
        "FENCE_ENABLE": ParamSpec(0.0, choices=(0.0, 1.0), integer=True),
        "FENCE_ACTION": ParamSpec(1.0, choices=(0.0, 1.0, 2.0, 4.0), integer=True),  # report, RTL, land, brake
        "RC_OVERRIDE_TIME": ParamSpec(3.0, 0.0, 120.0, units="s"),
        **sim_specs(speed),
    }


def sim_specs(speed: float) -> dict[str, ParamSpec]:
    """The emulator's own: SIM_SPEED (flight seconds per wall second), SIM_SP_COUNT (setpoints received)."""
    return {
        "SIM_SPEED": ParamSpec(speed, 0.01, 1000.0, units="x wall time"),
        "SIM_SP_COUNT": ParamSpec(0.0, read_only=True),
    }
