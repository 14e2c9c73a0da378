"""Pilot stick input over MAVLink: RC_CHANNELS_OVERRIDE (channels 1-4 roll, pitch, throttle, yaw, as
ArduPilot's default RCMAP) and MANUAL_CONTROL (PX4's joystick message) as one stick state.

Sticks are normalised: roll, pitch, yaw in [-1, 1] (right, forward, clockwise positive), throttle in
[0, 1] with 0.5 the centre (hold altitude). PWM follows ArduPilot: 1000-2000 µs, centre 1500, pitch
reversed (a low PWM is stick forward). In RC_CHANNELS_OVERRIDE a channel at 0 goes back to the
(absent) receiver, that is to the centre; UINT16_MAX leaves it as it was. Input older than the
timeout also returns to the centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PWM_MIN, PWM_MID, PWM_MAX = 1000.0, 1500.0, 2000.0
DEADZONE = 0.05  # fraction of half the stick travel
RC_RELEASE, RC_IGNORE = 0, 65535


@dataclass
class Sticks:
    """The latest stick positions and when (vehicle seconds) they came."""

    roll: float = 0.0
    pitch: float = 0.0
    throttle: float = 0.5
    yaw: float = 0.0
    received_s: float = -math.inf

    def deflection(self) -> float:
        """The largest stick deflection from centre, as a fraction of its travel (PX4's COM_RC_STICK_OV)."""
        return max(abs(self.roll), abs(self.pitch), abs(self.yaw), 2.0 * abs(self.throttle - 0.5))

    def centred(self) -> Sticks:
        return Sticks(received_s=self.received_s)

    def velocity_command(self, yaw_rad: float, max_horizontal_mps: float, max_up_mps: float,
                         max_down_mps: float, max_yaw_rate_rad_s: float) -> tuple[np.ndarray, float]:
        """(ENU velocity, yaw rate) a position-holding mode flies for these sticks."""
        forward = _dead(self.pitch) * max_horizontal_mps
        right = _dead(self.roll) * max_horizontal_mps
        # heading yaw (NED, clockwise from north): forward = (sin, cos) in (east, north); right = (cos, -sin)
        east = forward * math.sin(yaw_rad) + right * math.cos(yaw_rad)
        north = forward * math.cos(yaw_rad) - right * math.sin(yaw_rad)
        climb = _dead(2.0 * (self.throttle - 0.5))
        up = climb * (max_up_mps if climb > 0 else max_down_mps)
        return np.array([east, north, up]), _dead(self.yaw) * max_yaw_rate_rad_s


def _dead(v: float) -> float:
    if abs(v) <= DEADZONE:
        return 0.0
    return math.copysign((abs(v) - DEADZONE) / (1.0 - DEADZONE), v)


def _pwm_to_unit(pwm: float) -> float:
    return max(-1.0, min(1.0, (pwm - PWM_MID) / (PWM_MAX - PWM_MID)))


def from_rc_override(msg, previous: Sticks, now_s: float) -> Sticks:
    """Sticks after an RC_CHANNELS_OVERRIDE (channels 1-4)."""
    raw = (msg.chan1_raw, msg.chan2_raw, msg.chan3_raw, msg.chan4_raw)
    before = (previous.roll, -previous.pitch, 2.0 * previous.throttle - 1.0, previous.yaw)  # PWM-signed units
    # released (no receiver): centre, the autopilot holds; the throttle too (it does not cut the motors)
    unit = [b if v == RC_IGNORE else 0.0 if v == RC_RELEASE else _pwm_to_unit(float(v))
            for v, b in zip(raw, before, strict=True)]
    roll, pitch_pwm, throttle_unit, yaw = unit
    return Sticks(roll=roll, pitch=-pitch_pwm, throttle=(throttle_unit + 1.0) / 2.0, yaw=yaw, received_s=now_s)


def from_manual_control(msg, now_s: float) -> Sticks:
    """Sticks from MANUAL_CONTROL: x pitch (+forward), y roll (+right), z throttle 0..1000, r yaw; ±1000."""
    def unit(v: int) -> float:
        return max(-1.0, min(1.0, v / 1000.0))
    return Sticks(roll=unit(msg.y), pitch=unit(msg.x), throttle=max(0.0, min(1.0, msg.z / 1000.0)),
                  yaw=unit(msg.r), received_s=now_s)
