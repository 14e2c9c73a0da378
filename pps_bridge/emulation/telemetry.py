"""Telemetry the emulator derives from its flight state: attitude, GPS fix, sensor health.

Attitude: a multirotor tilts its thrust along the acceleration it flies: thrust = a - g, the body z
axis (down) along -(a - g). With the heading ψ (NED yaw) the roll and pitch follow from that axis
rotated into the heading frame, z_h = (cos φ sin θ, -sin φ, cos φ cos θ). A backend that models
attitude (PyBullet) gives the body axis itself.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from pps_bridge.frames import enu_to_ned

M = mavlink2
GRAVITY_MPS2 = 9.80665
# what the vehicle has and reports healthy (MAVSDK's health_all_ok needs gyro, accel, mag, GPS and home)
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
           | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_GPS
           | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_PREARM_CHECK | M.MAV_SYS_STATUS_SENSOR_BATTERY)
GPS_SATELLITES = 12
GPS_HDOP_CENTI = 80  # eph, epv: dilution of precision x 100
GPS_H_ACC_MM, GPS_V_ACC_MM = 500, 800


def sensor_bits(*, rc_present: bool, geofence: bool) -> tuple[int, int, int]:
    """SYS_STATUS (present, enabled, health): everything healthy; the RC receiver while stick input
    comes; the geofence while one is active."""
    bits = SENSORS
    if rc_present:
        bits |= M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
    if geofence:
        bits |= M.MAV_SYS_STATUS_GEOFENCE
    return bits, bits, bits


def tilt_from_axis(body_down_ned: np.ndarray, yaw_rad: float) -> tuple[float, float]:
    """(roll, pitch) rad of a body z axis (NED, unit) at heading ``yaw_rad``."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    x, y, z = body_down_ned
    xh, yh = c * x + s * y, -s * x + c * y  # rotate by -yaw about down
    pitch = math.atan2(xh, z)
    roll = math.atan2(-yh, math.hypot(xh, z))
    return roll, pitch


def body_axis_from_acceleration(accel_enu: np.ndarray) -> np.ndarray:
    """Body z axis (down, NED) of a multirotor flying acceleration ``accel_enu``."""
    a = enu_to_ned(accel_enu)
    thrust = a - np.array([0.0, 0.0, GRAVITY_MPS2])
    norm = float(np.linalg.norm(thrust))
    if norm < 1e-6:  # free fall: no thrust direction; call it level
        return np.array([0.0, 0.0, 1.0])
    return -thrust / norm


def body_axis_from_rpy(rpy_enu: np.ndarray) -> np.ndarray:
    """Body z axis (down, NED) of a backend's ENU roll/pitch/yaw (R = Rz Ry Rx)."""
    r, p, y = (float(v) for v in rpy_enu)
    up_enu = np.array([math.cos(r) * math.sin(p) * math.cos(y) + math.sin(r) * math.sin(y),
                       math.cos(r) * math.sin(p) * math.sin(y) - math.sin(r) * math.cos(y),
                       math.cos(r) * math.cos(p)])
    return -enu_to_ned(up_enu)


class AttitudeEstimate:
    """Roll/pitch from the flown acceleration (or the backend's body axis), yaw from the heading; rates
    by differences. Acceleration is low-pass filtered (time constant `tau_s`) as a controller's tilt is."""

    def __init__(self, tau_s: float = 0.1) -> None:
        self.tau_s = tau_s
        self.roll = self.pitch = self.yaw = 0.0
        self.rates = (0.0, 0.0, 0.0)
        self._accel = np.zeros(3)
        self._last_velocity: np.ndarray | None = None

    def update(self, velocity_enu: np.ndarray, dt_s: float, yaw_rad: float, yaw_rate: float,
               backend_rpy: np.ndarray | None = None) -> None:
        if dt_s <= 0:
            return
        if self._last_velocity is not None:
            accel = (velocity_enu - self._last_velocity) / dt_s
            k = min(1.0, dt_s / self.tau_s)
            self._accel = self._accel + k * (accel - self._accel)
        self._last_velocity = np.array(velocity_enu, dtype=float)
        if backend_rpy is not None and np.any(backend_rpy[:2]):
            axis = body_axis_from_rpy(backend_rpy)  # the thrust axis the backend flew
        else:
            axis = body_axis_from_acceleration(self._accel)
        roll, pitch = tilt_from_axis(axis, yaw_rad)
        self.rates = ((roll - self.roll) / dt_s, (pitch - self.pitch) / dt_s, yaw_rate)
        self.roll, self.pitch, self.yaw = roll, pitch, yaw_rad

    def grounded(self, yaw_rad: float) -> None:
        self.roll = self.pitch = 0.0
        self.yaw = yaw_rad
        self.rates = (0.0, 0.0, 0.0)
        self._accel[:] = 0.0
        self._last_velocity = None


def gps_raw_int(time_usec: int, lat_deg: float, lon_deg: float, alt_m: float, velocity_enu: np.ndarray):
    """A 3D fix with 12 satellites at the true position (the emulator's GPS is perfect, its accuracy
    fields say what a good receiver would)."""
    ground_speed = math.hypot(velocity_enu[0], velocity_enu[1])
    cog = (math.degrees(math.atan2(velocity_enu[0], velocity_enu[1])) % 360.0) if ground_speed > 0.05 else 0.0
    return M.MAVLink_gps_raw_int_message(
        time_usec, M.GPS_FIX_TYPE_3D_FIX, round(lat_deg * 1e7), round(lon_deg * 1e7), round(alt_m * 1000),
        GPS_HDOP_CENTI, GPS_HDOP_CENTI, round(ground_speed * 100), round(cog * 100) % 36000, GPS_SATELLITES,
        round(alt_m * 1000), GPS_H_ACC_MM, GPS_V_ACC_MM, 200, 0, 0)
