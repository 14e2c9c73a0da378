"""A MAVLink 2 vehicle emulator: our autopilot stand-in over a `swarm_env` flight backend.

One `VehicleEmulator` is one autopilot (system id ``index + 1``, component 1) speaking MAVLink 2 on
UDP with a PX4 or an ArduPilot (ArduCopter) personality. By default it follows PX4 SITL's port
convention: vehicle i sends its stream to 127.0.0.1:(14540 + i) and answers whoever talks to it
there, so ``udpin:127.0.0.1:14540`` (pymavlink, MAVSDK, QGroundControl, MAVProxy) finds vehicle 0.

The MAVLink surface it implements, message by message and per personality, is the table in
docs/pps_bridge.md ("The vehicle emulator"); the parts live in `pps_bridge.emulation` (parameters,
mission protocol, navigation, geofence, sticks, telemetry). In short:

* HEARTBEAT at 1 Hz (and at once on a mode or arming change); streams (SET_MESSAGE_INTERVAL changes
  them; defaults in `DEFAULT_STREAMS_HZ`): SYS_STATUS (all sensors healthy), ATTITUDE (from the
  flight state), LOCAL_POSITION_NED, GLOBAL_POSITION_INT and GPS_RAW_INT (3D fix around the
  configured home), EXTENDED_SYS_STATE, MISSION_CURRENT, SYSTEM_TIME; TIMESYNC answered; STATUSTEXT
  for mode changes, failsafes and refusals.
* COMMAND_ACK for every COMMAND_LONG / COMMAND_INT addressed to it: ACCEPTED, DENIED (also where a
  needed number is NaN or out of range), TEMPORARILY_REJECTED or UNSUPPORTED. Retries are idempotent.
* Arming: only on the ground, in a mode that allows it (PX4: POSCTL, ALTCTL, MANUAL, STABILIZED,
  LOITER, TAKEOFF, OFFBOARD with a live stream; ArduCopter: STABILIZE, ALT_HOLD, LOITER, GUIDED,
  POSHOLD); home is set where it arms; disarming only on the ground unless forced (param2 = 21196).
  Both disarm by themselves after landing (COM_DISARM_LAND / DISARM_DELAY).
* Takeoff (MAV_CMD_NAV_TAKEOFF, param7: PX4 AMSL, NaN = MIS_TAKEOFF_ALT; ArduCopter relative, in
  GUIDED): finite, above ground and under ``ceiling_m``. PX4 flies AUTO_TAKEOFF then Hold.
* External control: PX4 OFFBOARD (TEMPORARILY_REJECTED unless setpoints have been streaming > 2 Hz
  for 1 s; no setpoint for COM_OF_LOSS_T → Hold) and ArduCopter GUIDED (a velocity command holds for
  GUID_TIMEOUT, then the vehicle stops). SET_POSITION_TARGET_LOCAL_NED in LOCAL_NED,
  LOCAL_OFFSET_NED, BODY_NED and BODY_OFFSET_NED (body frames rotate by the heading), with yaw or
  yaw rate; SET_POSITION_TARGET_GLOBAL_INT; MAV_CMD_DO_REPOSITION (goto); targets never below
  ground nor over the ceiling; the geofence refuses targets outside it.
* Autonomous modes: RTL (climb, return home, land, disarm), missions (PX4 MISSION, ArduCopter
  AUTO; MAV_CMD_MISSION_START; any other mode pauses them), LAND. Mission and geofence upload,
  download and clear (`pps_bridge.emulation.mission`); the fence's breach action (GF_ACTION,
  FENCE_ACTION) on the position predicted 1 s ahead.
* Pilot input: RC_CHANNELS_OVERRIDE and MANUAL_CONTROL fly the manual/position modes; on PX4 sticks
  moved past COM_RC_STICK_OV take an auto mode over into POSCTL (COM_RC_OVERRIDE), as a pilot would.
* Datalink loss (PX4 ``NAV_DLL_ACT`` after ``COM_DL_LOSS_T``, ArduCopter ``FS_GCS_ENABLE`` after
  ``FS_GCS_TIMEOUT``; off by default, as on both autopilots): once a GCS or companion HEARTBEAT has
  been heard, none for the timeout (wall seconds, the heartbeat's own clock) while flying → hold, RTL
  or land, announced by STATUSTEXT; the mode stands when the link comes back. ArduCopter disarms
  on the ground instead.
* Parameters (PARAM_REQUEST_LIST/READ/SET) with their ranges: a set outside one is refused and
  answered with the value kept (`pps_bridge.emulation.params`).

Flight time runs ``speed`` times faster than wall time (protocol timeouts and stream rates stay in
wall time, like a real autopilot's), so a swarm demo can run faster than real time.

Lockstep (``lockstep=True``, PX4 SITL's lockstep idea with the companion as the clock): the vehicle's
clock and flight stop following wall time once its companion sends the first step command
(COMMAND_LONG ``MAV_CMD_USER_1``, param1 = flight microseconds to fly, a whole number of physics
steps; param2 = step sequence number, so a retried step is not flown twice). Each step flies the
current setpoint for exactly that long, sends LOCAL_POSITION_NED stamped with the new vehicle clock,
then the COMMAND_ACK with that clock (ms) in ``result_param2``; nothing moves between steps, and the
protocol timeouts (offboard loss, guided velocity timeout) count vehicle time. param1 = -1, or nothing
at all from the companion (its 1 Hz HEARTBEAT included) for ``lockstep_release_s`` of wall time, hands
the clock back to wall time (a lost companion never freezes a vehicle in the air; a companion that
only waits keeps it frozen). Without ``lockstep`` the command is UNSUPPORTED, as on a real autopilot.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from pps_bridge.emulation import sticks as stick_input
from pps_bridge.emulation.fence import Fence, fence_from_items
from pps_bridge.emulation.geo import EARTH_RADIUS_M, GeoOrigin
from pps_bridge.emulation.mission import POSITION_COMMANDS, MissionItem, MissionProtocol
from pps_bridge.emulation.navigation import MissionRunner, ReturnToLaunch
from pps_bridge.emulation.params import (
    ARDUPILOT_GCS_ACTIONS,
    DATALINK_TIMEOUT_RANGE_S,
    DEFAULT_DATALINK_TIMEOUT_S,
    PX4_DLL_ACTIONS,
    ParameterTable,
    ardupilot_specs,
    px4_specs,
)
from pps_bridge.emulation.telemetry import AttitudeEstimate, gps_raw_int, sensor_bits
from pps_bridge.errors import bridge_error
from pps_bridge.frames import enu_to_ned, ned_to_enu
from pps_bridge.mavlink_link import MavlinkUdpLink, udpout
from pps_bridge.modes import (
    ARDUCOPTER_MODES,
    PX4_MAIN,
    PX4_MODES,
    autopilot_type,
    check_personality,
    custom_mode_of,
    mode_name,
    px4_custom_mode,
)
from pps_bridge.oplog import log_event
from swarm_env.flight import FlightConfig, FlightSetpoints, make_flight_backend

M = mavlink2
log = logging.getLogger("pps_bridge.emulator")
DEFAULT_BASE_PORT = 14540
DEFAULT_STREAMS_HZ = {
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 20.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
}
ON_REQUEST = (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_HEARTBEAT)
FORCE_DISARM_MAGIC = 21196
PX4_ARMABLE = ("POSCTL", "ALTCTL", "MANUAL", "STABILIZED", "LOITER", "TAKEOFF", "OFFBOARD")
ARDUCOPTER_ARMABLE = ("STABILIZE", "ALT_HOLD", "LOITER", "GUIDED", "POSHOLD")
# modes the pilot's sticks fly (position held when centred); PX4's auto modes the sticks can take over
STICK_MODES = {"px4": ("POSCTL", "ALTCTL", "MANUAL", "STABILIZED", "ACRO"),
               "ardupilot": ("STABILIZE", "ALT_HOLD", "LOITER", "POSHOLD", "ACRO")}
PX4_AUTO_MODES = ("LOITER", "MISSION", "RTL", "TAKEOFF", "LAND", "READY")
MISSION_MODE = {"px4": "MISSION", "ardupilot": "AUTO"}
HOLD_MODES = {"px4": "LOITER", "ardupilot": "LOITER"}
GUIDED_VELOCITY_TIMEOUT_S = 3.0
PX4_OFFBOARD_LOSS_S = 1.0
PX4_STREAM_MIN_HZ = 2.0
PX4_STREAM_PROOF_S = 1.0
PX4_RC_LOSS_S = 0.5  # COM_RC_LOSS_T: MANUAL_CONTROL older than this is centred
AUTO_DISARM_AFTER_LANDING_S = 2.0
LANDING_SPEED_MPS = 0.7
TAKEOFF_REACHED_M = 0.25  # a little wider than the driver's 0.2 m, so the autopilot is done first
GROUND_CONTACT_M = 0.05
FENCE_PREDICT_S = 1.0  # PX4's GF_PREDICT: the breach check looks this far ahead
FLY_TO_BLEND_S = 1.0  # fly_to: a velocity leg until this many seconds out, then the position target
DEFAULT_RTL_ALT_M = {"px4": 60.0, "ardupilot": 15.0}  # RTL_RETURN_ALT, RTL_ALT (1500 cm)
LOCKSTEP_COMMAND = M.MAV_CMD_USER_1  # param1: flight microseconds to fly (-1: release), param2: sequence
LOCKSTEP_RELEASE = -1.0
IGNORE_POSITION = 0b111  # POSITION_TARGET_TYPEMASK X, Y, Z ignore bits
IGNORE_VELOCITY = 0b111000
IGNORE_YAW = 1 << 10
IGNORE_YAW_RATE = 1 << 11
LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)
GLOBAL_SETPOINT_FRAMES = (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                          M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
__all__ = ["DEFAULT_BASE_PORT", "EARTH_RADIUS_M", "LOCKSTEP_COMMAND", "LOCKSTEP_RELEASE", "EmulatorConfig",
           "EmulatorThread", "VehicleEmulator"]


def _number(value, low: float = -math.inf, high: float = math.inf) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) \
        and low <= value <= high


@dataclass
class EmulatorConfig:
    """One emulated vehicle: identity, personality, where it starts and how fast flight time runs."""

    index: int = 0
    personality: str = "px4"
    home_lat_deg: float = 47.397742  # PX4 SITL's default home (Zurich)
    home_lon_deg: float = 8.545594
    home_alt_m: float = 0.0  # AMSL of the boot position (0: AMSL altitudes equal relative ones)
    speed: float = 1.0
    max_speed_mps: float = 1.0
    max_accel_mps2: float = 2.0
    max_yaw_rate_deg_s: float = 45.0  # PX4's MPC_YAWRAUTO_MAX
    ceiling_m: float = 120.0  # no target, takeoff or mission item above this (m over home)
    rtl_altitude_m: float | None = None  # RTL_RETURN_ALT / RTL_ALT; None: the autopilot's default
    tick_hz: float = 100.0
    offboard_loss_timeout_s: float = PX4_OFFBOARD_LOSS_S
    guided_velocity_timeout_s: float = GUIDED_VELOCITY_TIMEOUT_S
    battery_autonomy_s: float = 1200.0
    rx_loss_prob: float = 0.0  # drop incoming packets at random (fault tests of the driver's retries)
    seed: int = 0
    physics_hz: float = 50.0  # the flight model's step (the kinematic simulation's is 20 Hz)
    lockstep: bool = False  # the companion's step commands drive the clock (see the module docstring)
    lockstep_release_s: float = 3.0  # wall seconds without any companion message before the clock runs free
    # datalink loss (NAV_DLL_ACT / FS_GCS_ENABLE): "off", "hold" (PX4 only), "rtl" or "land", after
    # ``datalink_loss_timeout_s`` (COM_DL_LOSS_T / FS_GCS_TIMEOUT; None: the autopilot's default, 10 / 5 s)
    datalink_loss_action: str = "off"
    datalink_loss_timeout_s: float | None = None

    def __post_init__(self) -> None:
        check_personality(self.personality)
        if not (isinstance(self.index, int) and not isinstance(self.index, bool) and 0 <= self.index <= 254):
            raise bridge_error("index", self.index, "an integer in [0, 254] (system id = index + 1)")
        if not _number(self.speed) or self.speed <= 0:
            raise bridge_error("speed", self.speed, "a finite number > 0 (flight seconds per wall second)")
        if not _number(self.home_lat_deg, -90.0, 90.0):
            raise bridge_error("home_lat_deg", self.home_lat_deg, "a latitude in [-90, 90] (degrees)")
        if not _number(self.home_lon_deg, -180.0, 180.0):
            raise bridge_error("home_lon_deg", self.home_lon_deg, "a longitude in [-180, 180] (degrees)")
        if not _number(self.home_alt_m, -500.0, 9000.0):
            raise bridge_error("home_alt_m", self.home_alt_m, "an altitude in [-500, 9000] (m AMSL)")
        if not _number(self.ceiling_m, 1.0, 1000.0):
            raise bridge_error("ceiling_m", self.ceiling_m, "a number in [1, 1000] (m)")
        if self.rtl_altitude_m is not None and not _number(self.rtl_altitude_m, 2.0, self.ceiling_m):
            raise bridge_error("rtl_altitude_m", self.rtl_altitude_m,
                               f"None or a number in [2, {self.ceiling_m:g}] (m)")
        if not (isinstance(self.physics_hz, (int, float)) and math.isfinite(self.physics_hz) and self.physics_hz > 0):
            raise bridge_error("physics_hz", self.physics_hz, "a finite number > 0 (Hz)")
        if not isinstance(self.lockstep, bool):
            raise bridge_error("lockstep", self.lockstep, (True, False))
        if not (isinstance(self.lockstep_release_s, (int, float)) and self.lockstep_release_s > 0):
            raise bridge_error("lockstep_release_s", self.lockstep_release_s, "a number > 0 (wall seconds)")
        actions = PX4_DLL_ACTIONS if self.personality == "px4" else ARDUPILOT_GCS_ACTIONS
        if self.datalink_loss_action not in actions:
            raise bridge_error("datalink_loss_action", self.datalink_loss_action, tuple(actions))
        low, high = DATALINK_TIMEOUT_RANGE_S[self.personality]
        if self.datalink_loss_timeout_s is None:
            self.datalink_loss_timeout_s = DEFAULT_DATALINK_TIMEOUT_S[self.personality]
        integer = self.personality == "px4"  # COM_DL_LOSS_T is an int32
        if not _number(self.datalink_loss_timeout_s, low, high) or (
                integer and self.datalink_loss_timeout_s != round(self.datalink_loss_timeout_s)):
            raise bridge_error("datalink_loss_timeout_s", self.datalink_loss_timeout_s,
                               f"{'a whole number' if integer else 'a number'} in [{low:g}, {high:g}] (s, "
                               f"{'COM_DL_LOSS_T' if integer else 'FS_GCS_TIMEOUT'})")


class VehicleEmulator:
    """One autopilot over a one-vehicle flight backend, in its local ENU frame around its boot position."""

    def __init__(self, config: EmulatorConfig, link: MavlinkUdpLink | None = None, *,
                 target: tuple[str, int] | None = None, physics: str = "kinematic") -> None:
        self.config = c = config
        self.personality = c.personality
        self.system_id = c.index + 1
        if link is None:
            target = target or ("127.0.0.1", DEFAULT_BASE_PORT + c.index)
            link = udpout(target, source_system=self.system_id, source_component=M.MAV_COMP_ID_AUTOPILOT1)
        self.link = link
        self.physics = physics
        self.flight = make_flight_backend(physics, FlightConfig(
            bounds_min_m=np.array([-1000.0, -1000.0, -1.0]), bounds_max_m=np.array([1000.0, 1000.0, 500.0]),
            hold=np.array([False]), static=np.array([False]), max_speed_mps=c.max_speed_mps,
            max_accel_mps2=c.max_accel_mps2, min_separation_m=0.0, physics_hz=float(c.physics_hz),
        ))
        self.rng = np.random.default_rng(c.seed)
        self.boot_wall_s = time.monotonic()
        self._wall0_s = self.boot_wall_s  # stream and heartbeat schedules run on wall time, always
        self.lockstep_engaged = False
        self._lockstep_clock_s = 0.0
        self._lockstep_seq = -1
        self._last_step_wall_s = -math.inf  # the last message from the companion in lockstep (wall)
        self.lockstep_releases = 0
        self.lockstep_steps = 0
        self.geo = GeoOrigin(c.home_lat_deg, c.home_lon_deg, c.home_alt_m)  # the boot position (EKF origin)
        self.position_m = np.zeros(3)  # local ENU (x east, y north, z up) around the boot position
        self.velocity_mps = np.zeros(3)
        self.home_m = np.zeros(3)  # set again where the vehicle arms
        self.yaw_rad = 0.0  # heading, NED convention (0 north, clockwise positive)
        self.yaw_target_rad: float | None = None
        self.yaw_rate_cmd: float | None = None
        self.attitude = AttitudeEstimate()
        self.flight_time_s = 0.0
        self.armed = False
        self.landed = True
        self.mode = "LOITER" if c.personality == "px4" else "STABILIZE"
        self.takeoff_alt_m: float | None = None
        self.landing = False
        self.landed_since_s: float | None = None
        self.target: tuple[str, np.ndarray] = ("position", np.zeros(3))
        self.goto: tuple[np.ndarray, float | None] | None = None  # DO_REPOSITION: (goal, speed)
        self.rtl: ReturnToLaunch | None = None
        self.mission_run: MissionRunner | None = None
        self.mission_current = 0
        self.mission_started = False  # ArduCopter: AUTO on the ground waits for MAV_CMD_MISSION_START
        self.fence = Fence()
        self.fence_breached = False
        self.sticks = stick_input.Sticks()
        self._stick_flying = False
        self.last_velocity_cmd_s = -math.inf
        self.setpoint_times: deque[float] = deque(maxlen=64)
        self.streams_hz = dict(DEFAULT_STREAMS_HZ)
        self._next_send: dict[int, float] = {}
        self._next_heartbeat = 0.0
        self._shown: tuple[str, bool] = ("", False)
        self.commands_seen: deque[tuple[int, int]] = deque(maxlen=256)  # (command, result)
        self.statustexts: deque[tuple[int, str]] = deque(maxlen=256)  # (severity, text) sent
        self._after_ack: list[Callable[[], None]] = []
        self._last_warning: dict[str, float] = {}
        rtl_alt = c.rtl_altitude_m if c.rtl_altitude_m is not None else DEFAULT_RTL_ALT_M[c.personality]
        rtl_alt = min(rtl_alt, c.ceiling_m)
        # the autopilot's own names for the settings it emulates (ground software reads and sets them),
        # plus SIM_* settings and read-outs of the emulator (SIM_SP_COUNT: setpoints received)
        datalink = {"datalink_loss_s": float(c.datalink_loss_timeout_s), "datalink_action": c.datalink_loss_action}
        if c.personality == "px4":
            specs = px4_specs(offboard_loss_s=c.offboard_loss_timeout_s, max_speed_mps=c.max_speed_mps,
                              disarm_after_s=AUTO_DISARM_AFTER_LANDING_S, ceiling_m=c.ceiling_m,
                              rtl_altitude_m=rtl_alt, speed=c.speed, **datalink)
        else:
            specs = ardupilot_specs(guided_timeout_s=c.guided_velocity_timeout_s, max_speed_mps=c.max_speed_mps,
                                    disarm_after_s=AUTO_DISARM_AFTER_LANDING_S, ceiling_m=c.ceiling_m,
                                    rtl_altitude_m=rtl_alt, speed=c.speed, **datalink)
        self.link_heartbeat_s: float | None = None  # the last GCS / companion HEARTBEAT (wall); None: never
        self.datalink_lost = False
        self.datalink_failsafes = 0
        self.params = ParameterTable(specs)
        self.setpoints_received = 0
        self.mission = MissionProtocol(self.link.send, ceiling_m=c.ceiling_m, on_change=self._plan_changed,
                                       home_item=self._home_item if c.personality == "ardupilot" else None,
                                       statustext=lambda text: self.statustext(text, M.MAV_SEVERITY_WARNING))
        self._grounded_backend(np.zeros(3))

    # --- time and flight ------------------------------------------------------------------
    def now_s(self) -> float:
        """The vehicle's clock: wall time since boot, or, in lockstep, the time the steps flew to."""
        if self.lockstep_engaged:
            return self._lockstep_clock_s
        return time.monotonic() - self.boot_wall_s

    @property
    def cruise_speed_mps(self) -> float:
        """Autonomous flight speed: MPC_XY_CRUISE / WPNAV_SPEED, within the flight model's limit."""
        speed = self.params["MPC_XY_CRUISE"] if self.personality == "px4" else self.params["WPNAV_SPEED"] / 100.0
        return max(0.05, min(speed, self.config.max_speed_mps))

    @cruise_speed_mps.setter
    def cruise_speed_mps(self, speed: float) -> None:
        speed = max(0.05, min(float(speed), self.config.max_speed_mps))
        if self.personality == "px4":
            self.params.put("MPC_XY_CRUISE", speed)
        else:
            self.params.put("WPNAV_SPEED", 100.0 * speed)

    def _grounded_backend(self, position: np.ndarray) -> None:
        self.flight.reset(position[None, :], self.rng)
        self.attitude.grounded(self.yaw_rad)

    def _clamped(self, kind: str, value: np.ndarray) -> np.ndarray:
        """Targets stay between the ground and the ceiling."""
        value = np.array(value, dtype=float)
        if kind == "position":
            value[2] = min(max(value[2], 0.0), self.config.ceiling_m)
        elif (value[2] < 0 and self.position_m[2] <= GROUND_CONTACT_M) or (
                value[2] > 0 and self.position_m[2] >= self.config.ceiling_m):
            value[2] = 0.0
        return value

    def _apply_target(self) -> None:
        kind, value = self.target
        value = self._clamped(kind, value)
        if kind == "velocity":
            self.flight.apply(FlightSetpoints.velocities(value[None, :]))
        else:
            self.flight.apply(FlightSetpoints.positions(value[None, :]))

    def _fly(self, wall_dt_s: float) -> None:
        self._fly_for(wall_dt_s * self.config.speed)

    def _fly_for(self, dt: float) -> None:
        """Fly ``dt`` seconds of flight time with the current target."""
        if self.landed:
            self.velocity_mps[:] = 0.0
            self._stick_liftoff()
            return
        self.flight_time_s += dt
        self._navigate()
        if self.landing:
            self.target = ("velocity", np.array([0.0, 0.0, -LANDING_SPEED_MPS]))
        self._apply_target()
        state = self.flight.advance(dt)
        self.position_m = np.array(state.positions_m[0])
        self.velocity_mps = np.array(state.velocities_mps[0])
        self._turn(dt)
        rpy = None if self.physics == "kinematic" else np.asarray(state.attitude_rpy_rad[0])
        self.attitude.update(self.velocity_mps, dt, self.yaw_rad, self._yaw_rate_now, rpy)
        if self.position_m[2] <= GROUND_CONTACT_M and (self.landing or self._descending()):
            self._touchdown()
            return
        if self.takeoff_alt_m is not None and abs(self.position_m[2] - self.takeoff_alt_m) < TAKEOFF_REACHED_M:
            self.takeoff_alt_m = None
            if self.personality == "px4" and self.mode == "TAKEOFF":
                self._set_mode("LOITER", "takeoff done")
        self._check_fence()

    def _descending(self) -> bool:
        """Flying into the ground (not taking off): a target at ground level or a descent."""
        if self.takeoff_alt_m is not None:
            return False
        kind, value = self.target
        return value[2] <= GROUND_CONTACT_M if kind == "position" else value[2] < 0.0

    def _touchdown(self) -> None:
        self.position_m[2] = 0.0
        self.velocity_mps[:] = 0.0
        self.landed, self.landing = True, False
        self.landed_since_s = self.now_s()
        self.takeoff_alt_m = None
        self.goto = None
        self._grounded_backend(self.position_m)
        self.statustext("Landing detected")

    def _turn(self, dt: float) -> None:
        max_rate = math.radians(self.config.max_yaw_rate_deg_s)
        rate = 0.0
        if self.yaw_rate_cmd is not None:
            rate = max(-max_rate, min(max_rate, self.yaw_rate_cmd))
        elif self.yaw_target_rad is not None:
            error = _wrap(self.yaw_target_rad - self.yaw_rad)
            rate = max(-max_rate, min(max_rate, error / dt)) if dt > 0 else 0.0
        self._yaw_rate_now = rate
        self.yaw_rad = _wrap(self.yaw_rad + rate * dt)

    _yaw_rate_now = 0.0

    def _mode_rules(self) -> None:
        self._datalink_rules()
        now = self.now_s()
        if self.personality == "px4" and self.mode == "OFFBOARD" and not self.landed:
            last = self.setpoint_times[-1] if self.setpoint_times else -math.inf
            if now - last > self.config.offboard_loss_timeout_s:
                self.statustext("Offboard lost: holding", M.MAV_SEVERITY_WARNING)
                self._hold_here("LOITER")
        if (self.personality == "ardupilot" and self.mode == "GUIDED" and self.goto is None
                and self.target[0] == "velocity" and not self.landing
                and now - self.last_velocity_cmd_s > self.config.guided_velocity_timeout_s):
            # the guided velocity command timed out: brake to a stop, then hold where it stopped
            self.yaw_rate_cmd = None
            if float(np.linalg.norm(self.velocity_mps)) < 0.02:
                self.target = ("position", self.position_m.copy())
            else:
                self.target = ("velocity", np.zeros(3))
        disarm_after = self.params["COM_DISARM_LAND" if self.personality == "px4" else "DISARM_DELAY"]
        if (self.armed and self.landed and self.landed_since_s is not None and not self.landing
                and disarm_after > 0 and now - self.landed_since_s > disarm_after):
            self.armed = False
            self.statustext("Disarmed after landing")
            if self.mode == "LAND":
                self.mode = "LOITER" if self.personality == "px4" else "LAND"

    def datalink_action(self) -> str:
        """The configured datalink-loss action by name ("off", "hold", "rtl", "land")."""
        if self.personality == "px4":
            code, actions = self.params["NAV_DLL_ACT"], PX4_DLL_ACTIONS
        else:
            code, actions = self.params["FS_GCS_ENABLE"], ARDUPILOT_GCS_ACTIONS
        return next((name for name, value in actions.items() if value == code), "off")

    def datalink_timeout_s(self) -> float:
        return self.params["COM_DL_LOSS_T" if self.personality == "px4" else "FS_GCS_TIMEOUT"]

    def _datalink_rules(self) -> None:
        """PX4's datalink-loss / ArduCopter's GCS failsafe: armed with a link heard once and silent for
        the timeout (wall time: the heartbeat's clock) → the configured action, once per loss."""
        action = self.datalink_action()
        if action == "off" or self.link_heartbeat_s is None or self.datalink_lost or not self.armed:
            return
        silent_s = time.monotonic() - self.link_heartbeat_s
        if silent_s <= self.datalink_timeout_s():
            return
        self.datalink_lost = True
        self.datalink_failsafes += 1
        mode = {"hold": HOLD_MODES[self.personality], "rtl": "RTL", "land": "LAND"}[action]
        name = "Data link lost" if self.personality == "px4" else "GCS Failsafe"
        log_event(log, logging.WARNING, "datalink_lost", silent_s=round(silent_s, 2), action=action, mode=self.mode,
                  landed=self.landed)
        if self.landed:
            if self.personality == "ardupilot":  # on the ground ArduCopter disarms instead
                self.statustext(f"{name}: disarming", M.MAV_SEVERITY_CRITICAL)
                self.arm(False, False)
            return
        self.statustext(f"{name}: {mode}", M.MAV_SEVERITY_CRITICAL)
        if self.mode != mode and not (mode == "RTL" and self.mode == "LAND"):
            self.request_mode(mode)

    def _heard_link(self, msg) -> None:
        """A GCS's or companion's HEARTBEAT: the datalink is alive (regained after a loss)."""
        if msg.type not in (M.MAV_TYPE_GCS, M.MAV_TYPE_ONBOARD_CONTROLLER):
            return
        self.link_heartbeat_s = time.monotonic()
        if self.datalink_lost:
            self.datalink_lost = False  # the failsafe's mode stands: the pilot or the companion changes it
            self.statustext("Data link regained")
            log_event(log, logging.INFO, "datalink_regained", mode=self.mode)

    def _hold_here(self, mode: str) -> None:
        self._set_mode(mode, "hold")
        self.landing = False
        self.target = ("position", self.position_m.copy())

    def stream_live(self) -> bool:
        """PX4's offboard proof of life: > 2 Hz for at least 1 s, the last one recent."""
        now = self.now_s()
        recent = [t for t in self.setpoint_times if now - t <= PX4_STREAM_PROOF_S]
        return (len(recent) >= PX4_STREAM_MIN_HZ * PX4_STREAM_PROOF_S + 1 and bool(self.setpoint_times)
                and now - self.setpoint_times[0] >= PX4_STREAM_PROOF_S
                and now - self.setpoint_times[-1] < 1.0 / PX4_STREAM_MIN_HZ)

    # --- main loop --------------------------------------------------------------------------
    def run(self, duration_s: float | None = None, stop=None) -> None:
        """Serve until ``duration_s`` (wall) has passed or ``stop()`` returns True."""
        start = time.monotonic()
        last = start
        period = 1.0 / self.config.tick_hz
        while (duration_s is None or time.monotonic() - start < duration_s) and not (stop and stop()):
            for msg in self.link.recv(timeout_s=period):
                if self.config.rx_loss_prob > 0 and self.rng.random() < self.config.rx_loss_prob:
                    continue
                if self.lockstep_engaged and msg.get_srcComponent() != M.MAV_COMP_ID_AUTOPILOT1:
                    self._last_step_wall_s = time.monotonic()  # the companion is alive
                self.handle(msg)
            now = time.monotonic()
            if self.lockstep_engaged and now - self._last_step_wall_s > self.config.lockstep_release_s:
                self.release_lockstep()
            if not self.lockstep_engaged:
                self._fly(now - last)
            last = now
            self._mode_rules()
            self._send_due()

    def tick(self, wall_dt_s: float) -> None:
        """One step without sockets' waiting (for in-process tests)."""
        for msg in self.link.recv(timeout_s=0.0):
            self.handle(msg)
        self._fly(wall_dt_s)
        self._mode_rules()
        self._send_due()

    # --- navigation: what the modes fly -------------------------------------------------------
    def fly_to(self, goal_m: np.ndarray, speed_mps: float | None = None) -> None:
        """Head for ``goal_m`` at ``speed_mps`` (default: the cruise speed), then hold there."""
        speed = min(speed_mps or self.cruise_speed_mps, self.config.max_speed_mps)
        goal = self._clamped("position", goal_m)
        delta = goal - self.position_m
        dist = float(np.linalg.norm(delta))
        if dist > speed * FLY_TO_BLEND_S:
            self.target = ("velocity", delta / dist * speed)
        else:
            self.target = ("position", goal)

    def begin_takeoff(self, altitude_m: float) -> bool:
        """Lift off towards ``altitude_m`` (m over the ground here); False when it cannot."""
        if not self.armed or not self.landed or not 0 < altitude_m <= self.config.ceiling_m:
            return False
        self.landed, self.landing = False, False
        self.landed_since_s = None
        self._grounded_backend(self.position_m)
        self.takeoff_alt_m = float(altitude_m)
        self.target = ("position", np.array([self.position_m[0], self.position_m[1], altitude_m]))
        return True

    def start_landing(self) -> None:
        if not self.landed:
            self.landing = True

    def _default_takeoff_alt_m(self) -> float:
        if self.personality == "px4":
            return self.params["MIS_TAKEOFF_ALT"]
        return max(self.params["PILOT_TKOFF_ALT"] / 100.0, 1.0)

    def _rtl_altitude_m(self) -> float:
        if self.personality == "px4":
            return self.params["RTL_RETURN_ALT"]
        return self.params["RTL_ALT"] / 100.0

    def _navigate(self) -> None:
        """Set the target for this step from the active mode's navigator, the pilot's sticks or a goto."""
        if self.mode == "RTL" and self.rtl is not None:
            self.rtl.step(self)
        elif self.mode == MISSION_MODE[self.personality] and self.mission_run is not None:
            if self.takeoff_alt_m is None and self.mission_run.state == "active":
                self.mission_run.step(self)
        elif self.goto is not None:
            self.fly_to(*self.goto)
        elif self.mode in STICK_MODES[self.personality]:
            self._fly_sticks()

    def _sticks_fresh(self) -> bool:
        timeout = PX4_RC_LOSS_S if self.personality == "px4" else self.params["RC_OVERRIDE_TIME"]
        return self.now_s() - self.sticks.received_s <= timeout

    def _fly_sticks(self) -> None:
        sticks = self.sticks if self._sticks_fresh() else self.sticks.centred()
        velocity, yaw_rate = sticks.velocity_command(self.yaw_rad, self.config.max_speed_mps,
                                                     self.config.max_speed_mps, LANDING_SPEED_MPS,
                                                     math.radians(self.config.max_yaw_rate_deg_s))
        if np.any(velocity) or yaw_rate:
            self.target = ("velocity", velocity)
            self.yaw_rate_cmd = yaw_rate
            self._stick_flying = True
        elif self._stick_flying:  # sticks back to centre: hold here
            self._stick_flying = False
            self.yaw_rate_cmd = None
            self.yaw_target_rad = self.yaw_rad
            self.target = ("position", self.position_m.copy())

    def _stick_liftoff(self) -> None:
        """Throttle up in a stick mode, armed on the ground: the vehicle takes off under the pilot."""
        if (self.armed and self.mode in STICK_MODES[self.personality] and self._sticks_fresh()
                and self.sticks.throttle > 0.5 + 2 * stick_input.DEADZONE):
            self.landed, self.landing = False, False
            self.landed_since_s = None
            self._grounded_backend(self.position_m)
            self._fly_sticks()

    def _check_fence(self) -> None:
        """The breach action once the position predicted `FENCE_PREDICT_S` ahead leaves the fence."""
        if not self.fence_active() or self.mode in ("RTL", "LAND") or self.landing:
            self.fence_breached = False
            return
        ahead = self.position_m + self.velocity_mps * FENCE_PREDICT_S
        inside = self.fence.contains(ahead) and self.fence.contains(self.position_m)
        if inside or self.fence_breached:
            self.fence_breached = not inside
            return
        self.fence_breached = True
        self.statustext("Geofence breach", M.MAV_SEVERITY_CRITICAL)
        if self.personality == "px4":
            action = {2: "LOITER", 3: "RTL", 5: "LAND"}.get(int(self.params["GF_ACTION"]))
        else:
            action = {1: "RTL", 2: "LAND", 4: "BRAKE"}.get(int(self.params["FENCE_ACTION"]))
        if action is not None:
            self.request_mode(action)

    def fence_active(self) -> bool:
        if self.fence.empty:
            return False
        if self.personality == "px4":
            return self.params["GF_ACTION"] != 0
        return self.params["FENCE_ENABLE"] == 1

    # --- missions -------------------------------------------------------------------------
    def _plan_changed(self, mission_type: int) -> None:
        if mission_type == M.MAV_MISSION_TYPE_FENCE:
            items = self.mission.plans[M.MAV_MISSION_TYPE_FENCE]
            self.fence = fence_from_items(items, lambda lat, lon: self.geo.to_local(lat, lon, self.geo.alt_m))
            self.fence_breached = False
            return
        self.mission_run = None
        self.mission_started = False
        self.mission_current = self._first_mission_seq()
        if self.mode == MISSION_MODE[self.personality]:
            self.statustext("Mission changed: holding", M.MAV_SEVERITY_WARNING)
            self.target = ("position", self.position_m.copy())

    def _first_mission_seq(self) -> int:
        return 1 if self.personality == "ardupilot" else 0

    def mission_items(self) -> list[MissionItem]:
        return self.mission.items(M.MAV_MISSION_TYPE_MISSION)

    def has_mission(self) -> bool:
        items = self.mission_items()[self._first_mission_seq():]
        return any(it.command in (*POSITION_COMMANDS, M.MAV_CMD_NAV_RETURN_TO_LAUNCH) for it in items)

    def _home_item(self) -> MissionItem:
        lat, lon, alt = self.geo.to_global(self.home_m)
        return MissionItem(0, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                           round(lat * 1e7), round(lon * 1e7), alt)

    def _start_mission_run(self) -> None:
        """Fly the mission from the current item (a paused one resumes it from the item's start)."""
        if self.mission_run is None or self.mission_run.state == "complete":
            self.mission_run = MissionRunner(
                self.mission_items(), self.mission_current, default_acceptance_m=self._acceptance_m,
                on_reached=self._item_reached, on_current=self._current_changed)
        else:
            self.mission_run.restart_item()
        self.send_message(M.MAVLINK_MSG_ID_MISSION_CURRENT)

    def _acceptance_m(self) -> float:
        return self.params["NAV_ACC_RAD"] if self.personality == "px4" else self.params["WPNAV_RADIUS"] / 100.0

    def _item_reached(self, seq: int) -> None:
        self.link.send(M.MAVLink_mission_item_reached_message(seq))

    def _current_changed(self, seq: int) -> None:
        self.mission_current = seq
        self.send_message(M.MAVLINK_MSG_ID_MISSION_CURRENT)

    def set_mission_current(self, seq: int) -> int:
        """MISSION_SET_CURRENT / MAV_CMD_DO_SET_MISSION_CURRENT; returns the MAV_RESULT."""
        items = self.mission_items()
        if not self._first_mission_seq() <= seq < len(items):
            return M.MAV_RESULT_DENIED
        self.mission_current = seq
        if self.mission_run is not None:
            self.mission_run.set_current(seq)
        else:
            self.send_message(M.MAVLINK_MSG_ID_MISSION_CURRENT)
        return M.MAV_RESULT_ACCEPTED

    def mission_state(self) -> int:
        if not self.has_mission():
            return M.MISSION_STATE_NO_MISSION
        run = self.mission_run
        if run is None:
            return M.MISSION_STATE_NOT_STARTED
        if run.state == "complete":
            return M.MISSION_STATE_COMPLETE
        return M.MISSION_STATE_ACTIVE if self.mode == MISSION_MODE[self.personality] else M.MISSION_STATE_PAUSED


    # --- outgoing ---------------------------------------------------------------------------
    def custom_mode(self) -> int:
        return custom_mode_of(self.personality, self.mode)

    def base_mode(self) -> int:
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if self.personality == "px4" and self.mode in ("OFFBOARD", "LOITER", "TAKEOFF", "LAND", "RTL", "MISSION"):
            base |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        elif self.personality == "ardupilot":
            base |= M.MAV_MODE_FLAG_STABILIZE_ENABLED
            if self.mode == "GUIDED":
                base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
            if self.mode in ("AUTO", "RTL", "LAND"):
                base |= M.MAV_MODE_FLAG_AUTO_ENABLED
        return base

    def heartbeat(self) -> None:
        state = M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY
        self.link.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, autopilot_type(self.personality),
                                                   self.base_mode(), self.custom_mode(), state, 3))

    def statustext(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        """Tell the operator (STATUSTEXT, at most 50 characters)."""
        self.statustexts.append((severity, text))
        self.link.send(M.MAVLink_statustext_message(severity, text[:50].encode(), 0, 0))

    def _warn_once_per_s(self, key: str, text: str) -> None:
        """A STATUSTEXT warning at most once a second for a repeated refusal (a stream of bad setpoints)."""
        now = time.monotonic()
        if now - self._last_warning.get(key, -math.inf) >= 1.0:
            self._last_warning[key] = now
            self.statustext(text, M.MAV_SEVERITY_WARNING)

    def _send_due(self) -> None:
        now = time.monotonic() - self._wall0_s
        shown = (self.mode, self.armed)
        if now >= self._next_heartbeat or shown != self._shown:  # a mode change is announced at once
            self._shown = shown
            self.heartbeat()
            self._next_heartbeat = now + 1.0
        for msg_id, hz in self.streams_hz.items():
            if hz <= 0:
                continue
            due = self._next_send.get(msg_id, 0.0)
            if now >= due:
                self.send_message(msg_id)
                self._next_send[msg_id] = max(due + 1.0 / hz, now)
        self.mission.poll()

    def time_boot_ms(self) -> int:
        return int(self.now_s() * 1000) & 0xFFFFFFFF

    def send_message(self, msg_id: int) -> bool:
        """Send one message by id; False if this emulator does not produce it."""
        t = self.time_boot_ms()
        ned = enu_to_ned(self.position_m)
        vned = enu_to_ned(self.velocity_mps)
        if msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            self.link.send(M.MAVLink_local_position_ned_message(t, *ned.astype(float), *vned.astype(float)))
        elif msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
            a = self.attitude
            self.link.send(M.MAVLink_attitude_message(t, a.roll, a.pitch, self.yaw_rad, *a.rates))
        elif msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
            remaining = max(0.0, 1.0 - self.flight_time_s / self.config.battery_autonomy_s)
            present, enabled, health = sensor_bits(rc_present=self._sticks_fresh(), geofence=self.fence_active())
            self.link.send(M.MAVLink_sys_status_message(present, enabled, health, 200, int(11100 + 1500 * remaining),
                                                        -1, round(100 * remaining), 0, 0, 0, 0, 0, 0))
        elif msg_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon, alt = self.geo.to_global(self.position_m)
            relative_mm = round((self.position_m[2] - self.home_m[2]) * 1000)
            heading_cdeg = round(math.degrees(self.yaw_rad) * 100) % 36000
            self.link.send(M.MAVLink_global_position_int_message(
                t, round(lat * 1e7), round(lon * 1e7), round(alt * 1000), relative_mm,
                *(round(v * 100) for v in vned), heading_cdeg))
        elif msg_id == M.MAVLINK_MSG_ID_GPS_RAW_INT:
            lat, lon, alt = self.geo.to_global(self.position_m)
            self.link.send(gps_raw_int(int(self.now_s() * 1e6), lat, lon, alt, self.velocity_mps))
        elif msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            if self.landed:
                landed = M.MAV_LANDED_STATE_ON_GROUND
            elif self.landing:
                landed = M.MAV_LANDED_STATE_LANDING
            elif self.takeoff_alt_m is not None:
                landed = M.MAV_LANDED_STATE_TAKEOFF
            else:
                landed = M.MAV_LANDED_STATE_IN_AIR
            self.link.send(M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, landed))
        elif msg_id == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            total = len(self.mission_items())
            in_mission = int(self.mode == MISSION_MODE[self.personality])
            self.link.send(M.MAVLink_mission_current_message(min(self.mission_current, max(total - 1, 0)), total,
                                                             self.mission_state(), in_mission))
        elif msg_id == M.MAVLINK_MSG_ID_SYSTEM_TIME:
            self.link.send(M.MAVLink_system_time_message(int(time.time() * 1e6), t))
        elif msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
            version = (1 << 24) | (14 << 16) if self.personality == "px4" else (4 << 24) | (5 << 16)
            self.link.send(M.MAVLink_autopilot_version_message(caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                                               0, 0, self.system_id))
        elif msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
            lat, lon, alt = self.geo.to_global(self.home_m)
            home_ned = enu_to_ned(self.home_m)
            self.link.send(M.MAVLink_home_position_message(
                round(lat * 1e7), round(lon * 1e7), round(alt * 1000), *home_ned.astype(float),
                [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0))
        elif msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            self.heartbeat()
        else:
            return False
        return True

    def lat_lon_deg(self) -> tuple[float, float]:
        """Latitude and longitude of the vehicle (flat-earth map around its boot position)."""
        lat, lon, _ = self.geo.to_global(self.position_m)
        return lat, lon

    def ack(self, command: int, result: int, msg=None, result_param2: int = 0) -> None:
        self.commands_seen.append((command, result))
        ts = getattr(msg, "get_srcSystem", lambda: 0)()
        tc = getattr(msg, "get_srcComponent", lambda: 0)()
        self.link.send(M.MAVLink_command_ack_message(command, result, 0, result_param2, ts, tc))
        after, self._after_ack = self._after_ack, []
        for send in after:
            send()

    # --- lockstep -----------------------------------------------------------------------------
    def release_lockstep(self) -> None:
        """The clock runs on wall time again, continuing from the vehicle time reached."""
        if self.lockstep_engaged:
            self.boot_wall_s = time.monotonic() - self._lockstep_clock_s
            self.lockstep_engaged = False
            self._lockstep_seq = -1  # the next companion (or this one, re-engaging) starts afresh
            self.lockstep_releases += 1

    def lockstep_step(self, step_us: float, seq: float) -> tuple[int, int]:
        """One step command (see the module docstring); returns (MAV_RESULT, vehicle clock in ms)."""
        if not self.config.lockstep:
            return M.MAV_RESULT_UNSUPPORTED, 0
        if not (math.isfinite(step_us) and math.isfinite(seq)):
            return M.MAV_RESULT_DENIED, 0
        self._last_step_wall_s = time.monotonic()
        if step_us == LOCKSTEP_RELEASE:
            self.release_lockstep()
            return M.MAV_RESULT_ACCEPTED, self.time_boot_ms()
        steps = round(step_us * 1e-6 * self.config.physics_hz)
        if step_us < 0 or abs(step_us - steps * 1e6 / self.config.physics_hz) > 0.5:
            return M.MAV_RESULT_DENIED, 0  # not a whole number of this vehicle's physics steps (to 0.5 µs)
        if not self.lockstep_engaged:
            self._lockstep_clock_s = self.now_s()
            self.lockstep_engaged = True
        if int(seq) != self._lockstep_seq:  # a retry (the same sequence number) is only answered
            self._lockstep_seq = int(seq)
            if steps:
                dt = steps / self.config.physics_hz
                self._lockstep_clock_s += dt
                self._fly_for(dt)
                self.lockstep_steps += steps
            self._mode_rules()
        self.send_message(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
        return M.MAV_RESULT_ACCEPTED, self.time_boot_ms() & 0x7FFFFFFF  # result_param2 is an int32

    # --- incoming ---------------------------------------------------------------------------
    def handle(self, msg) -> None:
        kind = msg.get_type()
        if getattr(msg, "target_system", 0) not in (0, self.system_id):
            return  # for another vehicle
        try:
            if kind == "HEARTBEAT":
                self._heard_link(msg)
            elif kind == "COMMAND_LONG":
                self.handle_command(msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                                  msg.param6, msg.param7], msg)
            elif kind == "COMMAND_INT":
                self.handle_command(msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.x / 1e7,
                                                  msg.y / 1e7, msg.z], msg, frame=msg.frame)
            elif kind == "SET_POSITION_TARGET_LOCAL_NED":
                self.handle_setpoint(msg)
            elif kind == "SET_POSITION_TARGET_GLOBAL_INT":
                self.handle_global_setpoint(msg)
            elif kind == "SET_MODE":
                self.request_mode_custom(msg.custom_mode)
            elif kind in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
                self.handle_param(msg)
            elif kind == "MISSION_SET_CURRENT":
                self.set_mission_current(msg.seq)
            elif kind == "TIMESYNC":
                if msg.tc1 == 0:  # a request (tc1 = 0): answer with our clock, theirs echoed
                    self.link.send(M.MAVLink_timesync_message(int(self.now_s() * 1e9), msg.ts1))
            elif kind == "RC_CHANNELS_OVERRIDE":
                self.handle_sticks(stick_input.from_rc_override(msg, self.sticks, self.now_s()))
            elif kind == "MANUAL_CONTROL":
                self.handle_sticks(stick_input.from_manual_control(msg, self.now_s()))
            elif kind.startswith("MISSION_"):
                self.mission.handle(msg)
        except (ValueError, TypeError, OverflowError, KeyError, IndexError):
            pass  # a wrong-but-decodable message is ignored, as autopilots do (commands are answered DENIED)

    # parameters
    def handle_param(self, msg) -> None:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for name in self.params.names:
                self._send_param(name)
        elif kind == "PARAM_REQUEST_READ":
            if 0 <= msg.param_index < len(self.params):
                self._send_param(self.params.names[msg.param_index])
            elif msg.param_index < 0 and msg.param_id in self.params:
                self._send_param(msg.param_id)
        else:
            name, value = msg.param_id, float(msg.param_value)
            if name not in self.params:
                self._warn_once_per_s("param:" + name, f"Unknown parameter {name}")
                return
            if self.params.set(name, value):
                self._apply_params()
            else:
                spec = self.params.specs[name]
                self.statustext(f"{name} {value:g} refused: {spec.allowed_text()}", M.MAV_SEVERITY_WARNING)
            self._send_param(name)  # the value it holds now: the new one, or the one kept

    def _send_param(self, name: str) -> None:
        self.link.send(M.MAVLink_param_value_message(name.encode(), float(self.params[name]), M.MAV_PARAM_TYPE_REAL32,
                                                     len(self.params), self.params.index(name)))

    def _apply_params(self) -> None:
        if self.personality == "px4":
            self.config.offboard_loss_timeout_s = self.params["COM_OF_LOSS_T"]
        else:
            self.config.guided_velocity_timeout_s = self.params["GUID_TIMEOUT"]
        self.config.speed = self.params["SIM_SPEED"]

    # setpoints
    def _external_control(self) -> bool:
        """Whether setpoints steer now: PX4 in OFFBOARD, ArduCopter in GUIDED past takeoff; flying."""
        if self.personality == "px4" and self.mode != "OFFBOARD":
            return False  # proof of life only
        if self.personality == "ardupilot" and (self.mode != "GUIDED" or self.takeoff_alt_m is not None):
            return False
        return not (self.landed or self.landing)

    def _count_setpoint(self) -> None:
        self.setpoint_times.append(self.now_s())
        self.setpoints_received += 1
        self.params.put("SIM_SP_COUNT", float(self.setpoints_received))

    def handle_setpoint(self, msg) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: position or velocity (body frames rotate by the heading)."""
        mask, frame = msg.type_mask, msg.coordinate_frame
        use_position, use_velocity = not mask & IGNORE_POSITION, not mask & IGNORE_VELOCITY
        used = ([msg.x, msg.y, msg.z] if use_position else []) + ([msg.vx, msg.vy, msg.vz] if use_velocity else [])
        if frame not in LOCAL_FRAMES:
            self._warn_once_per_s("frame", f"Setpoint frame {frame} unsupported")
            return
        if not all(math.isfinite(v) for v in used):
            return
        self._count_setpoint()
        if not self._external_control():
            return
        if use_position:
            offset = np.array([msg.x, msg.y, msg.z], dtype=float)
            if frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
                offset = self._body_to_ned(offset)
            here = enu_to_ned(self.position_m) if frame != M.MAV_FRAME_LOCAL_NED else np.zeros(3)
            if not self._steer_to(ned_to_enu(here + offset)):
                return
        elif use_velocity:
            v = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
            if frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
                v = self._body_to_ned(v)
            self._steer_velocity(ned_to_enu(v))
        else:
            return  # acceleration-only setpoints are not flown
        self._steer_yaw(mask, msg.yaw, msg.yaw_rate)

    def handle_global_setpoint(self, msg) -> None:
        """SET_POSITION_TARGET_GLOBAL_INT: a global position (AMSL or relative altitude) or an NED velocity."""
        mask, frame = msg.type_mask, msg.coordinate_frame
        use_position, use_velocity = not mask & IGNORE_POSITION, not mask & IGNORE_VELOCITY
        if frame not in GLOBAL_SETPOINT_FRAMES:
            self._warn_once_per_s("frame", f"Setpoint frame {frame} unsupported")
            return
        if not all(math.isfinite(v) for v in ([msg.alt] if use_position else [])
                   + ([msg.vx, msg.vy, msg.vz] if use_velocity else [])):
            return
        self._count_setpoint()
        if not self._external_control():
            return
        if use_position:
            alt_amsl = msg.alt if frame == M.MAV_FRAME_GLOBAL_INT else msg.alt + self.geo.alt_m + self.home_m[2]
            if not self._steer_to(self.geo.to_local(msg.lat_int / 1e7, msg.lon_int / 1e7, alt_amsl)):
                return
        elif use_velocity:
            self._steer_velocity(ned_to_enu([msg.vx, msg.vy, msg.vz]))
        else:
            return
        self._steer_yaw(mask, msg.yaw, msg.yaw_rate)

    def _body_to_ned(self, frd: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return np.array([c * frd[0] - s * frd[1], s * frd[0] + c * frd[1], frd[2]])

    def _steer_to(self, goal_enu: np.ndarray) -> bool:
        """A position target from outside: within ground and ceiling; refused outside the geofence."""
        if self.fence_active() and not self.fence.contains(goal_enu):
            self._warn_once_per_s("fence", "Setpoint outside geofence: refused")
            return False
        self.goto = None
        self.target = ("position", self._clamped("position", goal_enu))
        return True

    def _steer_velocity(self, v_enu: np.ndarray) -> None:
        speed_cap = self.config.max_speed_mps
        if self.personality == "px4":
            speed_cap = min(speed_cap, self.params["MPC_XY_VEL_MAX"])
        norm = float(np.linalg.norm(v_enu))
        self.goto = None
        self.target = ("velocity", v_enu if norm <= speed_cap else v_enu * speed_cap / norm)
        self.last_velocity_cmd_s = self.now_s()

    def _steer_yaw(self, mask: int, yaw: float, yaw_rate: float) -> None:
        if not mask & IGNORE_YAW and math.isfinite(yaw):
            self.yaw_target_rad, self.yaw_rate_cmd = _wrap(yaw), None
        elif not mask & IGNORE_YAW_RATE and math.isfinite(yaw_rate):
            self.yaw_target_rad, self.yaw_rate_cmd = None, yaw_rate
        else:
            self.yaw_target_rad, self.yaw_rate_cmd = self.yaw_rad, None

    # sticks
    def handle_sticks(self, sticks: stick_input.Sticks) -> None:
        """New stick input; on PX4, sticks moved far enough take an auto (or offboard) mode over."""
        self.sticks = sticks
        if self.personality != "px4" or self.landed:
            return
        override = int(self.params["COM_RC_OVERRIDE"])
        takes = (self.mode in PX4_AUTO_MODES and override & 1) or (self.mode == "OFFBOARD" and override & 2)
        if takes and sticks.deflection() > self.params["COM_RC_STICK_OV"] / 100.0:
            self.statustext("Pilot took over using sticks: POSCTL", M.MAV_SEVERITY_WARNING)
            self.request_mode("POSCTL")

    # modes
    def request_mode_custom(self, custom_mode: int) -> int:
        name = mode_name("px4", custom_mode) if self.personality == "px4" else mode_name("ardupilot", custom_mode)
        return self.request_mode(name)

    def _set_mode(self, name: str, reason: str = "") -> None:
        if name != self.mode:
            self.statustext(f"Mode {name}" + (f" ({reason})" if reason else ""))
        self.mode = name

    def request_mode(self, name: str) -> int:
        """Change mode by name; returns the MAV_RESULT an autopilot would ack with."""
        if self.personality == "px4":
            if name not in PX4_MODES:
                return M.MAV_RESULT_DENIED
            if name == "OFFBOARD" and not self.stream_live():
                self._warn_once_per_s("offboard", "Offboard refused: no setpoint stream")
                return M.MAV_RESULT_TEMPORARILY_REJECTED
            if name == "TAKEOFF":
                return self.takeoff(math.nan)
        elif name not in ARDUCOPTER_MODES:
            return M.MAV_RESULT_DENIED
        if name == self.mode:
            return M.MAV_RESULT_ACCEPTED
        mission_mode = name == MISSION_MODE[self.personality]
        if mission_mode and not self.has_mission():
            self.statustext(f"{name} refused: no mission", M.MAV_SEVERITY_WARNING)
            return M.MAV_RESULT_DENIED
        self.goto = None
        self.yaw_rate_cmd = None
        self._stick_flying = False
        if name == "LAND":
            self._set_mode("LAND")
            if not self.landed:
                self.landing = True
            return M.MAV_RESULT_ACCEPTED
        self._set_mode(name)
        self.landing = False
        self.target = ("position", self.position_m.copy())
        self.rtl = ReturnToLaunch(self._rtl_altitude_m()) if name == "RTL" else None
        if mission_mode:
            self._enter_mission()
        return M.MAV_RESULT_ACCEPTED

    def _enter_mission(self) -> None:
        self._start_mission_run()
        on_ground = self.landed and self.armed
        if on_ground and (self.personality == "px4" or self.mission_started):
            self._mission_liftoff()

    def _mission_liftoff(self) -> None:
        """Armed on the ground starting a mission: take off to its takeoff item (or the default)."""
        run = self.mission_run
        item = run.items[run.current] if run is not None and run.state == "active" else None
        if item is not None and item.command == M.MAV_CMD_NAV_TAKEOFF:
            self.begin_takeoff(min(max(float(item.z), 0.5), self.config.ceiling_m))
        else:
            self.begin_takeoff(self._default_takeoff_alt_m())

    def arm(self, arm: bool, force: bool) -> int:
        if arm:
            if self.armed:
                return M.MAV_RESULT_ACCEPTED
            allowed = PX4_ARMABLE if self.personality == "px4" else ARDUCOPTER_ARMABLE
            if self.mode not in allowed or (self.mode == "OFFBOARD" and not self.stream_live()):
                self.statustext(f"Arming denied: not in {self.mode}", M.MAV_SEVERITY_WARNING)
                return M.MAV_RESULT_DENIED if self.personality == "ardupilot" else M.MAV_RESULT_TEMPORARILY_REJECTED
            if not self.landed:
                return M.MAV_RESULT_DENIED
            self.armed = True
            self.landed_since_s = self.now_s()
            self.home_m = self.position_m.copy()  # home is where it arms
            self.statustext("Armed")
            return M.MAV_RESULT_ACCEPTED
        if not self.armed:
            return M.MAV_RESULT_ACCEPTED
        if not self.landed and not force:
            self.statustext("Disarming denied: flying", M.MAV_SEVERITY_WARNING)
            return M.MAV_RESULT_DENIED
        self.armed = False
        if not self.landed:  # forced disarm in the air: it falls; we put it on the ground
            self.statustext("Disarmed in flight", M.MAV_SEVERITY_CRITICAL)
            self.position_m[2] = 0.0
            self.landed, self.landing = True, False
            self._grounded_backend(self.position_m)
        return M.MAV_RESULT_ACCEPTED

    def takeoff(self, altitude_m: float) -> int:
        """MAV_CMD_NAV_TAKEOFF: ``altitude_m`` over home (NaN: the default, PX4 only)."""
        if math.isnan(altitude_m) and self.personality == "px4":  # no altitude given: PX4 climbs to MIS_TAKEOFF_ALT
            altitude_m = self._default_takeoff_alt_m()
        if not (math.isfinite(altitude_m) and 0 < altitude_m <= self.config.ceiling_m):
            self.statustext(f"Takeoff denied: altitude {altitude_m:g} m (0, {self.config.ceiling_m:g}]",
                            M.MAV_SEVERITY_WARNING)
            return M.MAV_RESULT_DENIED
        if not self.armed:
            self.statustext("Takeoff denied: disarmed", M.MAV_SEVERITY_WARNING)
            return M.MAV_RESULT_DENIED
        if self.personality == "ardupilot" and self.mode != "GUIDED":
            self.statustext("Takeoff denied: not in GUIDED", M.MAV_SEVERITY_WARNING)
            return M.MAV_RESULT_DENIED
        if not self.landed:
            return M.MAV_RESULT_ACCEPTED if self.takeoff_alt_m is not None else M.MAV_RESULT_DENIED
        self.begin_takeoff(float(altitude_m))
        if self.personality == "px4":
            self._set_mode("TAKEOFF")
        return M.MAV_RESULT_ACCEPTED

    # commands
    def handle_command(self, command: int, p: list[float], msg=None, frame: int | None = None) -> None:
        """Answer every command with a COMMAND_ACK; a number it needs that is NaN or absurd → DENIED."""
        if command == LOCKSTEP_COMMAND and self.config.lockstep:
            result, clock_ms = self.lockstep_step(p[0], p[1])
            self.ack(command, result, msg, clock_ms)
            return
        self._after_ack = []
        try:
            result = self._command(command, p, frame)
        except (ValueError, TypeError, OverflowError, KeyError, IndexError):
            result = M.MAV_RESULT_DENIED  # e.g. int(NaN): a needed number was not one
            self._after_ack = []
        self.ack(command, result, msg)

    def _command(self, command: int, p: list[float], frame: int | None) -> int:
        def need(*indices: int) -> None:
            for i in indices:
                if not math.isfinite(p[i]):
                    raise ValueError(f"param{i + 1} is not a number")

        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            need(0)
            return self.arm(p[0] > 0.5, math.isfinite(p[1]) and round(p[1]) == FORCE_DISARM_MAGIC)
        if command == M.MAV_CMD_DO_SET_MODE:
            need(0, 1)
            if self.personality == "px4":
                main = int(p[1])
                if main == PX4_MAIN["AUTO"]:
                    need(2)
                return self.request_mode_custom(px4_custom_mode(main, int(p[2]) if main == PX4_MAIN["AUTO"] else 0))
            return self.request_mode_custom(int(p[1]))
        if command == M.MAV_CMD_NAV_TAKEOFF:
            altitude = p[6]
            if self.personality == "px4" and math.isfinite(altitude):
                altitude = altitude - self.geo.alt_m - self.home_m[2]  # PX4's param7 is AMSL
            return self.takeoff(altitude)
        if command == M.MAV_CMD_NAV_LAND:
            return self.request_mode("LAND")
        if command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.request_mode("RTL")
        if command == M.MAV_CMD_DO_REPOSITION:
            return self.reposition(p, frame)
        if command == M.MAV_CMD_MISSION_START:
            return self.start_mission(p)
        if command == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            need(0)
            return self.set_mission_current(int(p[0]))
        if command == M.MAV_CMD_DO_CHANGE_SPEED:
            need(1)
            if p[1] in (-1.0, -2.0):
                return M.MAV_RESULT_ACCEPTED  # no change
            if not 0 < p[1] <= 100.0:
                return M.MAV_RESULT_DENIED
            self.cruise_speed_mps = p[1]
            if self.goto is not None:
                self.goto = (self.goto[0], self.cruise_speed_mps)
            return M.MAV_RESULT_ACCEPTED
        if command == M.MAV_CMD_CONDITION_YAW:
            need(0)
            if not 0.0 <= p[0] <= 360.0:
                return M.MAV_RESULT_DENIED
            heading = math.radians(p[0])
            if math.isfinite(p[3]) and p[3] > 0.5:  # relative: param3 the direction (-1 counter-clockwise)
                heading = self.yaw_rad + (-heading if math.isfinite(p[2]) and p[2] < 0 else heading)
            self.yaw_target_rad, self.yaw_rate_cmd = _wrap(heading), None
            return M.MAV_RESULT_ACCEPTED
        if command == M.MAV_CMD_DO_SET_HOME:
            if math.isfinite(p[0]) and p[0] > 0.5:
                self.home_m = self.position_m.copy()
            else:
                need(4, 5, 6)
                if not (-90 <= p[4] <= 90 and -180 <= p[5] <= 180):
                    return M.MAV_RESULT_DENIED
                self.home_m = self.geo.to_local(p[4], p[5], p[6])
            self._after_ack.append(lambda: self.send_message(M.MAVLINK_MSG_ID_HOME_POSITION))
            return M.MAV_RESULT_ACCEPTED
        if command == M.MAV_CMD_DO_FENCE_ENABLE and self.personality == "ardupilot":
            need(0)
            if p[0] not in (0.0, 1.0):
                return M.MAV_RESULT_DENIED
            self.params.set("FENCE_ENABLE", p[0])
            return M.MAV_RESULT_ACCEPTED
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            need(0, 1)
            msg_id, interval_us = int(p[0]), p[1]
            if not self._can_send(msg_id):
                return M.MAV_RESULT_DENIED
            if interval_us == 0:
                self.streams_hz[msg_id] = DEFAULT_STREAMS_HZ.get(msg_id, 0.0)
            elif interval_us < 0:
                self.streams_hz[msg_id] = 0.0
            else:
                self.streams_hz[msg_id] = min(1e6 / interval_us, 200.0)
            return M.MAV_RESULT_ACCEPTED
        if command == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            need(0)
            msg_id = int(p[0])
            if not self._can_send(msg_id):
                return M.MAV_RESULT_DENIED
            hz = self.streams_hz.get(msg_id, 0.0)
            interval = round(1e6 / hz) if hz > 0 else -1
            self._after_ack.append(lambda: self.link.send(M.MAVLink_message_interval_message(msg_id, interval)))
            return M.MAV_RESULT_ACCEPTED
        if command == M.MAV_CMD_REQUEST_MESSAGE:
            need(0)
            msg_id = int(p[0])
            if not self._can_send(msg_id):
                return M.MAV_RESULT_DENIED
            self._after_ack.append(lambda: self.send_message(msg_id))
            return M.MAV_RESULT_ACCEPTED
        if command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._after_ack.append(lambda: self.send_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_UNSUPPORTED

    def reposition(self, p: list[float], frame: int | None) -> int:
        """MAV_CMD_DO_REPOSITION (goto): param1 speed (≤ 0 / NaN: cruise), param2 bit 0 change mode,
        param4 yaw (NaN: keep), lat/lon (NaN: here), altitude (NaN: keep; AMSL, or relative in a
        relative-altitude frame). PX4 flies it in Hold, ArduCopter in GUIDED."""
        if not self.armed or self.landed:
            self.statustext("Reposition denied: not flying", M.MAV_SEVERITY_WARNING)
            return M.MAV_RESULT_DENIED
        here_lat, here_lon, here_alt = self.geo.to_global(self.position_m)
        lat = p[4] if math.isfinite(p[4]) else here_lat
        lon = p[5] if math.isfinite(p[5]) else here_lon
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0) or math.isinf(p[6]):
            return M.MAV_RESULT_DENIED
        if math.isnan(p[6]):
            alt_amsl = here_alt
        elif frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            alt_amsl = p[6] + self.geo.alt_m + self.home_m[2]
        else:
            alt_amsl = p[6]
        goal = self.geo.to_local(lat, lon, alt_amsl)
        if not 0.0 <= goal[2] <= self.config.ceiling_m:
            self.statustext(f"Reposition denied: altitude {goal[2]:.1f} m", M.MAV_SEVERITY_WARNING)
            return M.MAV_RESULT_DENIED
        if self.fence_active() and not self.fence.contains(goal):
            self.statustext("Reposition denied: outside geofence", M.MAV_SEVERITY_WARNING)
            return M.MAV_RESULT_DENIED
        change_mode = math.isfinite(p[1]) and int(p[1]) & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        mode = "LOITER" if self.personality == "px4" else "GUIDED"
        if self.mode != mode:
            if not change_mode:
                return M.MAV_RESULT_DENIED
            result = self.request_mode(mode)
            if result != M.MAV_RESULT_ACCEPTED:
                return result
        speed = p[0] if math.isfinite(p[0]) and p[0] > 0 else None
        self.goto = (goal, speed)
        if math.isfinite(p[3]):
            self.yaw_target_rad, self.yaw_rate_cmd = _wrap(p[3]), None
        return M.MAV_RESULT_ACCEPTED

    def start_mission(self, p: list[float]) -> int:
        """MAV_CMD_MISSION_START: armed, with a mission; param1 the first item (0: the current one)."""
        if not self.armed:
            self.statustext("Mission start denied: disarmed", M.MAV_SEVERITY_WARNING)
            return M.MAV_RESULT_DENIED
        if not self.has_mission():
            self.statustext("Mission start denied: no mission", M.MAV_SEVERITY_WARNING)
            return M.MAV_RESULT_DENIED
        first = int(p[0]) if math.isfinite(p[0]) and p[0] > 0 else None
        if first is not None and self.set_mission_current(first) != M.MAV_RESULT_ACCEPTED:
            return M.MAV_RESULT_DENIED
        self.mission_started = True
        mode = MISSION_MODE[self.personality]
        if self.mode == mode:
            self._enter_mission() if self.landed else self._start_mission_run()
            return M.MAV_RESULT_ACCEPTED
        return self.request_mode(mode)

    def _can_send(self, msg_id: int) -> bool:
        return msg_id in DEFAULT_STREAMS_HZ or msg_id in ON_REQUEST

    def close(self) -> None:
        self.flight.close()
        self.link.close()


class EmulatorThread:
    """An emulated vehicle served from a thread of this process (tests, notebooks, benchmarks)."""

    def __init__(self, config: EmulatorConfig, port: int, host: str = "127.0.0.1", **link_kwargs) -> None:
        link = udpout((host, port), source_system=config.index + 1, source_component=M.MAV_COMP_ID_AUTOPILOT1,
                      **link_kwargs)
        self.emulator = VehicleEmulator(config, link)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self.emulator.run, kwargs={"stop": self._stop.is_set}, daemon=True)

    def start(self) -> EmulatorThread:
        self.thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(timeout=5)
        self.emulator.close()


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
