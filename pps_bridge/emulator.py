"""A MAVLink 2 vehicle emulator: our autopilot stand-in over a `swarm_env` flight backend.

One `VehicleEmulator` is one autopilot (system id ``index + 1``, component 1) speaking MAVLink 2 on
UDP with a PX4 or an ArduPilot (ArduCopter) personality. By default it follows PX4 SITL's port
convention: vehicle i sends its stream to 127.0.0.1:(14540 + i) and answers whoever talks to it
there, so ``udpin:127.0.0.1:14540`` (pymavlink, MAVSDK, QGroundControl, MAVProxy) finds vehicle 0.

What it implements (and the rules the tests check):

* HEARTBEAT at 1 Hz: MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4 or _ARDUPILOTMEGA, base mode with
  CUSTOM_MODE_ENABLED (+ SAFETY_ARMED), the personality's ``custom_mode``, STANDBY/ACTIVE state.
* Streams (SET_MESSAGE_INTERVAL changes them; defaults in `DEFAULT_STREAMS_HZ`): SYS_STATUS,
  ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, EXTENDED_SYS_STATE. AUTOPILOT_VERSION (with
  MAVLink 2, mission-int, command-int, set-position-target-local-NED capability flags) and
  HOME_POSITION on MAV_CMD_REQUEST_MESSAGE (or REQUEST_AUTOPILOT_CAPABILITIES).
* COMMAND_ACK for every COMMAND_LONG / COMMAND_INT: ACCEPTED, DENIED, TEMPORARILY_REJECTED or
  UNSUPPORTED. Repeated commands (retries) are idempotent.
* Arming: only on the ground, in a mode that allows it (PX4: POSCTL, ALTCTL, MANUAL, STABILIZED,
  LOITER, TAKEOFF, OFFBOARD with a live stream; ArduCopter: STABILIZE, ALT_HOLD, LOITER, GUIDED,
  POSHOLD); disarming only on the ground unless forced (param2 = 21196). Both disarm by themselves
  after landing.
* Takeoff (MAV_CMD_NAV_TAKEOFF, param7 = altitude; home is at 0 m AMSL so AMSL = relative): PX4
  needs armed, flies AUTO_TAKEOFF then Hold (AUTO_LOITER); ArduCopter needs armed and GUIDED and
  stays in GUIDED. MAV_CMD_NAV_LAND or the LAND mode lands.
* PX4 offboard: switching to OFFBOARD is TEMPORARILY_REJECTED unless setpoints have been streaming
  (> 2 Hz for at least 1 s); in OFFBOARD, no setpoint for ``offboard_loss_timeout_s`` (PX4's
  COM_OF_LOSS_T, 1 s) → Hold. ArduCopter GUIDED: a velocity command holds for 3 s, then the vehicle
  stops (position targets persist), as ArduCopter's guided pos/vel controller times out.
* Parameters (PARAM_REQUEST_LIST/READ/SET) for its few settings; an empty mission list.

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

import math
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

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
from swarm_env.flight import FlightConfig, FlightSetpoints, make_flight_backend

M = mavlink2
DEFAULT_BASE_PORT = 14540
DEFAULT_STREAMS_HZ = {
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 20.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
}
FORCE_DISARM_MAGIC = 21196
PX4_ARMABLE = ("POSCTL", "ALTCTL", "MANUAL", "STABILIZED", "LOITER", "TAKEOFF", "OFFBOARD")
ARDUCOPTER_ARMABLE = ("STABILIZE", "ALT_HOLD", "LOITER", "GUIDED", "POSHOLD")
GUIDED_VELOCITY_TIMEOUT_S = 3.0
PX4_OFFBOARD_LOSS_S = 1.0
PX4_STREAM_MIN_HZ = 2.0
PX4_STREAM_PROOF_S = 1.0
AUTO_DISARM_AFTER_LANDING_S = 2.0
LANDING_SPEED_MPS = 0.7
TAKEOFF_REACHED_M = 0.25  # a little wider than the driver's 0.2 m, so the autopilot is done first
EARTH_RADIUS_M = 6_378_137.0
LOCKSTEP_COMMAND = M.MAV_CMD_USER_1  # param1: flight microseconds to fly (-1: release), param2: sequence
LOCKSTEP_RELEASE = -1.0
IGNORE_POSITION = 0b111  # POSITION_TARGET_TYPEMASK X, Y, Z ignore bits
IGNORE_VELOCITY = 0b111000


@dataclass
class EmulatorConfig:
    """One emulated vehicle: identity, personality, where it starts and how fast flight time runs."""

    index: int = 0
    personality: str = "px4"
    home_lat_deg: float = 47.397742  # PX4 SITL's default home (Zurich)
    home_lon_deg: float = 8.545594
    speed: float = 1.0
    max_speed_mps: float = 1.0
    max_accel_mps2: float = 2.0
    tick_hz: float = 100.0
    offboard_loss_timeout_s: float = PX4_OFFBOARD_LOSS_S
    guided_velocity_timeout_s: float = GUIDED_VELOCITY_TIMEOUT_S
    battery_autonomy_s: float = 1200.0
    rx_loss_prob: float = 0.0  # drop incoming packets at random (fault tests of the driver's retries)
    seed: int = 0
    physics_hz: float = 50.0  # the flight model's step (the kinematic simulation's is 20 Hz)
    lockstep: bool = False  # the companion's step commands drive the clock (see the module docstring)
    lockstep_release_s: float = 3.0  # wall seconds without any companion message before the clock runs free

    def __post_init__(self) -> None:
        check_personality(self.personality)
        if not (isinstance(self.physics_hz, (int, float)) and math.isfinite(self.physics_hz) and self.physics_hz > 0):
            raise bridge_error("physics_hz", self.physics_hz, "a finite number > 0 (Hz)")
        if not isinstance(self.lockstep, bool):
            raise bridge_error("lockstep", self.lockstep, (True, False))
        if not (isinstance(self.lockstep_release_s, (int, float)) and self.lockstep_release_s > 0):
            raise bridge_error("lockstep_release_s", self.lockstep_release_s, "a number > 0 (wall seconds)")


class VehicleEmulator:
    """One autopilot over a one-vehicle flight backend, in its local ENU frame around home."""

    def __init__(self, config: EmulatorConfig, link: MavlinkUdpLink | None = None, *,
                 target: tuple[str, int] | None = None, physics: str = "kinematic") -> None:
        self.config = c = config
        self.personality = c.personality
        self.system_id = c.index + 1
        if link is None:
            target = target or ("127.0.0.1", DEFAULT_BASE_PORT + c.index)
            link = udpout(target, source_system=self.system_id, source_component=M.MAV_COMP_ID_AUTOPILOT1)
        self.link = link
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
        self.position_m = np.zeros(3)  # local ENU (x east, y north, z up) around home
        self.velocity_mps = np.zeros(3)
        self.flight_time_s = 0.0
        self.armed = False
        self.landed = True
        self.mode = "LOITER" if c.personality == "px4" else "STABILIZE"
        self.takeoff_alt_m: float | None = None
        self.landing = False
        self.landed_since_s: float | None = None
        self.target: tuple[str, np.ndarray] = ("position", np.zeros(3))
        self.last_velocity_cmd_s = -math.inf
        self.setpoint_times: deque[float] = deque(maxlen=64)
        self.streams_hz = dict(DEFAULT_STREAMS_HZ)
        self._next_send: dict[int, float] = {}
        self._next_heartbeat = 0.0
        self._shown: tuple[str, bool] = ("", False)
        self.commands_seen: deque[tuple[int, int]] = deque(maxlen=256)  # (command, result)
        # the autopilot's own names for the settings it emulates (ground software reads and sets them),
        # plus SIM_* read-outs of the emulator (SIM_SP_COUNT: setpoints received)
        if c.personality == "px4":
            own = {"COM_OF_LOSS_T": c.offboard_loss_timeout_s, "MIS_TAKEOFF_ALT": 2.5,
                   "MPC_XY_VEL_MAX": c.max_speed_mps, "COM_DISARM_LAND": AUTO_DISARM_AFTER_LANDING_S}
        else:
            own = {"GUID_TIMEOUT": c.guided_velocity_timeout_s, "PILOT_TKOFF_ALT": 0.0,
                   "WPNAV_SPEED": 100.0 * c.max_speed_mps, "DISARM_DELAY": AUTO_DISARM_AFTER_LANDING_S}
        self.params = {**own, "SIM_SPEED": c.speed, "SIM_SP_COUNT": 0.0}
        self.setpoints_received = 0
        self._grounded_backend(np.zeros(3))

    # --- time and flight ------------------------------------------------------------------
    def now_s(self) -> float:
        """The vehicle's clock: wall time since boot, or, in lockstep, the time the steps flew to."""
        if self.lockstep_engaged:
            return self._lockstep_clock_s
        return time.monotonic() - self.boot_wall_s

    def _grounded_backend(self, position: np.ndarray) -> None:
        self.flight.reset(position[None, :], self.rng)

    def _apply_target(self) -> None:
        kind, value = self.target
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
            return
        self.flight_time_s += dt
        if self.landing:
            self.target = ("velocity", np.array([0.0, 0.0, -LANDING_SPEED_MPS]))
        self._apply_target()
        state = self.flight.advance(dt)
        self.position_m = np.array(state.positions_m[0])
        self.velocity_mps = np.array(state.velocities_mps[0])
        if self.landing and self.position_m[2] <= 0.05:
            self.position_m[2] = 0.0
            self.velocity_mps[:] = 0.0
            self.landed, self.landing = True, False
            self.landed_since_s = self.now_s()
            self._grounded_backend(self.position_m)
        if self.takeoff_alt_m is not None and abs(self.position_m[2] - self.takeoff_alt_m) < TAKEOFF_REACHED_M:
            self.takeoff_alt_m = None
            if self.personality == "px4" and self.mode == "TAKEOFF":
                self.mode = "LOITER"

    def _mode_rules(self) -> None:
        now = self.now_s()
        if self.personality == "px4" and self.mode == "OFFBOARD" and not self.landed:
            last = self.setpoint_times[-1] if self.setpoint_times else -math.inf
            if now - last > self.config.offboard_loss_timeout_s:
                self._hold_here("LOITER")
        if (self.personality == "ardupilot" and self.target[0] == "velocity" and not self.landing
                and now - self.last_velocity_cmd_s > self.config.guided_velocity_timeout_s):
            # the guided velocity command timed out: brake to a stop, then hold where it stopped
            if float(np.linalg.norm(self.velocity_mps)) < 0.02:
                self.target = ("position", self.position_m.copy())
            else:
                self.target = ("velocity", np.zeros(3))
        if (self.armed and self.landed and self.landed_since_s is not None and not self.landing
                and now - self.landed_since_s > AUTO_DISARM_AFTER_LANDING_S):
            self.armed = False
            if self.mode == "LAND":
                self.mode = "LOITER" if self.personality == "px4" else "LAND"

    def _hold_here(self, mode: str) -> None:
        self.mode = mode
        self.landing = False
        self.target = ("position", self.position_m.copy())

    def stream_live(self) -> bool:
        """PX4's offboard proof of life: > 2 Hz for at least 1 s, the last one recent."""
        now = self.now_s()
        recent = [t for t in self.setpoint_times if now - t <= PX4_STREAM_PROOF_S]
        return (len(recent) >= PX4_STREAM_MIN_HZ * PX4_STREAM_PROOF_S + 1 and bool(self.setpoint_times)
                and now - self.setpoint_times[-1] < 1.0 / PX4_STREAM_MIN_HZ
                and now - self.setpoint_times[0] >= PX4_STREAM_PROOF_S)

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
        return base

    def heartbeat(self) -> None:
        state = M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY
        self.link.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, autopilot_type(self.personality),
                                                   self.base_mode(), self.custom_mode(), state, 3))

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
            self.link.send(M.MAVLink_attitude_message(t, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        elif msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
            remaining = max(0.0, 1.0 - self.flight_time_s / self.config.battery_autonomy_s)
            sensors = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                       | M.MAV_SYS_STATUS_SENSOR_GPS)
            self.link.send(M.MAVLink_sys_status_message(sensors, sensors, sensors, 200, int(11100 + 1500 * remaining),
                                                        -1, round(100 * remaining), 0, 0, 0, 0, 0, 0))
        elif msg_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon = self.lat_lon_deg()
            alt_mm = round(self.position_m[2] * 1000)
            self.link.send(M.MAVLink_global_position_int_message(
                t, int(lat * 1e7), int(lon * 1e7), alt_mm, alt_mm,
                *(round(v * 100) for v in vned), 0))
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
        elif msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
            version = (1 << 24) | (14 << 16) if self.personality == "px4" else (4 << 24) | (5 << 16)
            self.link.send(M.MAVLink_autopilot_version_message(caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                                               0, 0, self.system_id))
        elif msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
            lat, lon = self.config.home_lat_deg, self.config.home_lon_deg
            self.link.send(M.MAVLink_home_position_message(int(lat * 1e7), int(lon * 1e7), 0, 0.0, 0.0, 0.0,
                                                           [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0))
        elif msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            self.heartbeat()
        else:
            return False
        return True

    def lat_lon_deg(self) -> tuple[float, float]:
        """Flat-earth map of the local ENU position around home (fine over a room or a field)."""
        lat0 = self.config.home_lat_deg
        lat = lat0 + math.degrees(self.position_m[1] / EARTH_RADIUS_M)
        lon = self.config.home_lon_deg + math.degrees(
            self.position_m[0] / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
        return lat, lon

    def ack(self, command: int, result: int, msg=None, result_param2: int = 0) -> None:
        self.commands_seen.append((command, result))
        ts = getattr(msg, "get_srcSystem", lambda: 0)()
        tc = getattr(msg, "get_srcComponent", lambda: 0)()
        self.link.send(M.MAVLink_command_ack_message(command, result, 0, result_param2, ts, tc))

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
        try:
            if kind == "COMMAND_LONG":
                if msg.target_system in (0, self.system_id):
                    self.handle_command(msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                                      msg.param6, msg.param7], msg)
            elif kind == "COMMAND_INT":
                if msg.target_system in (0, self.system_id):
                    self.handle_command(msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.x / 1e7,
                                                      msg.y / 1e7, msg.z], msg)
            elif kind == "SET_POSITION_TARGET_LOCAL_NED":
                if msg.target_system in (0, self.system_id):
                    self.handle_setpoint(msg)
            elif kind == "SET_MODE":
                if msg.target_system in (0, self.system_id):
                    self.request_mode_custom(msg.custom_mode)
            elif kind == "PARAM_REQUEST_LIST":
                for i, name in enumerate(self.params):
                    self._send_param(name, i)
            elif kind == "PARAM_REQUEST_READ":
                name = msg.param_id if msg.param_index < 0 else list(self.params)[msg.param_index] \
                    if msg.param_index < len(self.params) else None
                if name in self.params:
                    self._send_param(name, list(self.params).index(name))
            elif kind == "PARAM_SET":
                if (msg.param_id in self.params and not msg.param_id.startswith("SIM_")
                        and math.isfinite(msg.param_value)):
                    self.params[msg.param_id] = float(msg.param_value)
                    self._apply_params()
                    self._send_param(msg.param_id, list(self.params).index(msg.param_id))
            elif kind == "MISSION_REQUEST_LIST":
                self.link.send(M.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), 0,
                                                               getattr(msg, "mission_type", 0)))
        except (ValueError, TypeError, OverflowError, KeyError, IndexError):
            pass  # a wrong-but-decodable message is ignored, as autopilots do

    def _send_param(self, name: str, index: int) -> None:
        self.link.send(M.MAVLink_param_value_message(name.encode(), float(self.params[name]),
                                                     M.MAV_PARAM_TYPE_REAL32, len(self.params), index))

    def _apply_params(self) -> None:
        if self.personality == "px4":
            self.config.offboard_loss_timeout_s = self.params["COM_OF_LOSS_T"]
        else:
            self.config.guided_velocity_timeout_s = self.params["GUID_TIMEOUT"]

    def handle_setpoint(self, msg) -> None:
        now = self.now_s()
        values = [msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz]
        if not all(math.isfinite(v) for v in values) or msg.coordinate_frame != M.MAV_FRAME_LOCAL_NED:
            return
        self.setpoint_times.append(now)
        self.setpoints_received += 1
        self.params["SIM_SP_COUNT"] = float(self.setpoints_received)
        if self.personality == "px4" and self.mode != "OFFBOARD":
            return  # proof of life only
        if self.personality == "ardupilot" and (self.mode != "GUIDED" or self.takeoff_alt_m is not None):
            return
        if self.landed or self.landing:
            return
        if not msg.type_mask & IGNORE_POSITION:
            self.target = ("position", ned_to_enu([msg.x, msg.y, msg.z]))
        elif not msg.type_mask & IGNORE_VELOCITY:
            speed_cap = self.config.max_speed_mps
            v = ned_to_enu([msg.vx, msg.vy, msg.vz])
            norm = float(np.linalg.norm(v))
            self.target = ("velocity", v if norm <= speed_cap else v * speed_cap / norm)
            self.last_velocity_cmd_s = now

    def request_mode_custom(self, custom_mode: int) -> int:
        name = mode_name("px4", custom_mode) if self.personality == "px4" else mode_name("ardupilot", custom_mode)
        return self.request_mode(name)

    def request_mode(self, name: str) -> int:
        """Change mode by name; returns the MAV_RESULT an autopilot would ack with."""
        if self.personality == "px4":
            if name not in PX4_MODES:
                return M.MAV_RESULT_DENIED
            if name == "OFFBOARD" and not self.stream_live():
                return M.MAV_RESULT_TEMPORARILY_REJECTED
            if name == "TAKEOFF":
                return self.takeoff(math.nan)
        elif name not in ARDUCOPTER_MODES:
            return M.MAV_RESULT_DENIED
        if name == self.mode:
            return M.MAV_RESULT_ACCEPTED
        if name == "LAND":
            self.mode = "LAND"
            if not self.landed:
                self.landing = True
            return M.MAV_RESULT_ACCEPTED
        self.mode = name
        self.landing = False
        self.target = ("position", self.position_m.copy())
        return M.MAV_RESULT_ACCEPTED

    def arm(self, arm: bool, force: bool) -> int:
        if arm:
            if self.armed:
                return M.MAV_RESULT_ACCEPTED
            allowed = PX4_ARMABLE if self.personality == "px4" else ARDUCOPTER_ARMABLE
            if self.mode not in allowed or (self.mode == "OFFBOARD" and not self.stream_live()):
                return M.MAV_RESULT_DENIED if self.personality == "ardupilot" else M.MAV_RESULT_TEMPORARILY_REJECTED
            self.armed = True
            self.landed_since_s = self.now_s()
            return M.MAV_RESULT_ACCEPTED
        if not self.armed:
            return M.MAV_RESULT_ACCEPTED
        if not self.landed and not force:
            return M.MAV_RESULT_DENIED
        self.armed = False
        if not self.landed:  # forced disarm in the air: it falls; we put it on the ground
            self.position_m[2] = 0.0
            self.landed, self.landing = True, False
            self._grounded_backend(self.position_m)
        return M.MAV_RESULT_ACCEPTED

    def takeoff(self, altitude_m: float) -> int:
        if not math.isfinite(altitude_m):  # no altitude given: PX4 climbs to MIS_TAKEOFF_ALT
            altitude_m = self.params.get("MIS_TAKEOFF_ALT", 2.5)
        if not self.armed or altitude_m <= 0:
            return M.MAV_RESULT_DENIED
        if self.personality == "ardupilot" and self.mode != "GUIDED":
            return M.MAV_RESULT_DENIED
        if not self.landed:
            return M.MAV_RESULT_ACCEPTED if self.takeoff_alt_m is not None else M.MAV_RESULT_DENIED
        self.landed, self.landing = False, False
        self.landed_since_s = None
        self._grounded_backend(self.position_m)
        self.takeoff_alt_m = float(altitude_m)
        self.target = ("position", np.array([self.position_m[0], self.position_m[1], altitude_m]))
        if self.personality == "px4":
            self.mode = "TAKEOFF"
        return M.MAV_RESULT_ACCEPTED

    def handle_command(self, command: int, p: list[float], msg=None) -> None:
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            result = self.arm(p[0] > 0.5, round(p[1]) == FORCE_DISARM_MAGIC if math.isfinite(p[1]) else False)
        elif command == M.MAV_CMD_DO_SET_MODE:
            if self.personality == "px4":
                main, sub = int(p[1]), int(p[2])
                custom = px4_custom_mode(main, sub if main == PX4_MAIN["AUTO"] else 0)
            else:
                custom = int(p[1])
            result = self.request_mode_custom(custom)
        elif command == M.MAV_CMD_NAV_TAKEOFF:
            result = self.takeoff(p[6])
        elif command == M.MAV_CMD_NAV_LAND:
            result = self.request_mode("LAND")
        elif command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id, interval_us = int(p[0]), p[1]
            if interval_us == 0:
                self.streams_hz[msg_id] = DEFAULT_STREAMS_HZ.get(msg_id, 0.0)
            elif interval_us < 0:
                self.streams_hz[msg_id] = 0.0
            else:
                self.streams_hz[msg_id] = 1e6 / interval_us
            result = M.MAV_RESULT_ACCEPTED if msg_id in DEFAULT_STREAMS_HZ else M.MAV_RESULT_DENIED
            if result == M.MAV_RESULT_DENIED:
                self.streams_hz.pop(msg_id, None)
        elif command == M.MAV_CMD_REQUEST_MESSAGE:
            self.ack(command, M.MAV_RESULT_ACCEPTED if self._can_send(int(p[0])) else M.MAV_RESULT_DENIED, msg)
            self.send_message(int(p[0]))
            return
        elif command == LOCKSTEP_COMMAND and self.config.lockstep:
            result, clock_ms = self.lockstep_step(p[0], p[1])
            self.ack(command, result, msg, clock_ms)
            return
        elif command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.ack(command, M.MAV_RESULT_ACCEPTED, msg)
            self.send_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            return
        else:
            result = M.MAV_RESULT_UNSUPPORTED
        self.ack(command, result, msg)

    @staticmethod
    def _can_send(msg_id: int) -> bool:
        return msg_id in DEFAULT_STREAMS_HZ or msg_id in (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                                         M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_HEARTBEAT)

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
