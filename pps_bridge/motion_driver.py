"""The MAVLink motion driver: one vehicle, PX4 (offboard) or ArduPilot (guided), over one link.

A background thread receives telemetry (LOCAL_POSITION_NED, ATTITUDE, SYS_STATUS, HEARTBEAT,
EXTENDED_SYS_STATE) into LUT_L0 in the world frame, sends the companion computer's HEARTBEAT at
1 Hz (MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, component MAV_COMP_ID_ONBOARD_COMPUTER)
and streams the current setpoint as SET_POSITION_TARGET_LOCAL_NED at ``stream_hz`` (10 Hz by
default, well above PX4's 2 Hz offboard proof of life) — before and while the vehicle is in offboard.
Every setpoint passes the `SetpointGuard` (geofence, speed limit) before it is sent.

Commands (COMMAND_LONG) wait for their COMMAND_ACK and are re-sent with ``confirmation`` + 1 after
``ack_timeout_s``, up to ``retries`` times; a refusal raises `CommandRejectedError` with the result,
no answer raises `CommandTimeoutError`. These are for setting up (takeoff, streams); in flight the
supervisor uses `request_mode`, which sends once and never waits (the heartbeat says when it took).
The autopilot's personality comes from its HEARTBEAT.

``lockstep_step`` drives a lockstep vehicle's clock (our emulator's ``--lockstep``, see
`pps_bridge.emulator`): the current setpoint, then the step command; it returns the telemetry stamped
with the clock the step reached.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from pps_bridge.emulator import LOCKSTEP_COMMAND, LOCKSTEP_RELEASE
from pps_bridge.errors import BridgeError, bridge_error
from pps_bridge.frames import VehicleFrame
from pps_bridge.mavlink_link import MavlinkUdpLink
from pps_bridge.modes import EXTERNAL_MODE, HOLD_MODE, LAND_MODE, mode_name, personality_of_autopilot, set_mode_params
from pps_bridge.register import RegisterPlane
from pps_bridge.safety import SetpointGuard

M = mavlink2
TYPE_MASK_POSITION = 0x0DF8  # use x, y, z; ignore velocity, acceleration, yaw, yaw rate
TYPE_MASK_VELOCITY = 0x0DC7  # use vx, vy, vz
RESULT_NAMES = {v: k for k, v in vars(M).items() if k.startswith("MAV_RESULT_") and isinstance(v, int)}


class CommandRejectedError(BridgeError):
    """The autopilot answered a command with something other than ACCEPTED."""

    def __init__(self, command: int, result: int) -> None:
        self.command, self.result = command, result
        super().__init__(f"command {command}: autopilot answered {RESULT_NAMES.get(result, result)}")


class CommandTimeoutError(BridgeError):
    """No COMMAND_ACK after every retry."""


@dataclass(frozen=True)
class VehicleTelemetry:
    """The vehicle as last reported, in the world frame (z up)."""

    position_m: np.ndarray
    velocity_mps: np.ndarray
    received_s: float
    time_boot_ms: int = -1  # the vehicle's clock when it sent the report


class MavlinkMotionDriver:
    """See the module docstring. ``start()`` the thread, ``connect()`` to wait for the autopilot."""

    def __init__(self, link: MavlinkUdpLink, frame: VehicleFrame, guard: SetpointGuard, *,
                 register: RegisterPlane | None = None, writer: str = "mavlink", stream_hz: float = 10.0,
                 ack_timeout_s: float = 0.5, retries: int = 3, target_system: int | None = None) -> None:
        if not (math.isfinite(stream_hz) and stream_hz > 2.0):
            raise bridge_error("stream_hz", stream_hz, "a number > 2 (PX4 leaves offboard below 2 Hz)")
        if not (isinstance(retries, int) and retries >= 0):
            raise bridge_error("retries", retries, "an integer >= 0")
        self.link, self.frame, self.guard = link, frame, guard
        self.register = register or RegisterPlane()
        self.writer = writer
        self.stream_hz = float(stream_hz)
        self.ack_timeout_s, self.retries = float(ack_timeout_s), retries
        self.target_system = target_system
        self.target_component = M.MAV_COMP_ID_AUTOPILOT1
        self.personality: str | None = None
        self.mode = ""
        self.armed = False
        self.landed_state = M.MAV_LANDED_STATE_UNDEFINED
        self.last_heartbeat_s = -math.inf
        self.telemetry: VehicleTelemetry | None = None
        self.on_telemetry: Callable[[VehicleTelemetry], None] | None = None
        self._setpoint: tuple[str, np.ndarray] | None = None
        self._setpoint_lock = threading.RLock()
        self._streaming = False
        self._acks: dict[int, tuple[int, int]] = {}  # command -> (result, result_param2)
        self._lockstep_seq = 0
        self._lockstep_clock_ms: int | None = None  # the vehicle clock the last step reached
        self.lockstep_clock_jumps = 0  # steps whose clock moved by more than the step (the vehicle ran free)
        self._cond = threading.Condition()
        self._running = False
        self._thread: threading.Thread | None = None
        self.setpoints_sent = 0
        self.messages_received = 0

    # --- lifecycle --------------------------------------------------------------------------
    def start(self) -> MavlinkMotionDriver:
        self._running = True
        self._thread = threading.Thread(target=self._loop, name="mavlink-driver", daemon=True)
        self._thread.start()
        return self

    def connect(self, timeout_s: float = 10.0) -> str:
        """Wait for the autopilot's HEARTBEAT; returns its personality ("px4" or "ardupilot")."""
        self._wait_until(lambda: self.personality is not None, timeout_s,
                         f"no autopilot HEARTBEAT within {timeout_s} s")
        return self.personality

    def _wait_until(self, ready: Callable[[], bool], timeout_s: float, timeout_message: str) -> None:
        """Wait (on the receive thread's notifications) until ``ready()``; CommandTimeoutError after
        ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not ready():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise CommandTimeoutError(timeout_message)
                self._cond.wait(left)

    def close(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.link.close()

    def heartbeat_age_s(self) -> float:
        return time.monotonic() - self.last_heartbeat_s

    # --- thread -----------------------------------------------------------------------------
    def _loop(self) -> None:
        next_hb = 0.0
        next_sp = 0.0
        while self._running:
            for msg in self.link.recv(timeout_s=0.005):
                self._handle(msg)
            now = time.monotonic()
            if now >= next_hb:
                self.link.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID,
                                                           0, 0, M.MAV_STATE_ACTIVE, 3))
                next_hb = now + 1.0
            if self._streaming and now >= next_sp:
                self._send_setpoint()
                next_sp = max(next_sp + 1.0 / self.stream_hz, now)

    def _handle(self, msg) -> None:
        if self.target_system is not None and msg.get_srcSystem() != self.target_system:
            return
        if msg.get_srcComponent() != M.MAV_COMP_ID_AUTOPILOT1:
            return
        self.messages_received += 1
        kind = msg.get_type()
        now = time.monotonic()
        l0 = self.register["LUT_L0"]
        if kind == "HEARTBEAT":
            personality = personality_of_autopilot(msg.autopilot)
            if personality is None:
                return
            with self._cond:
                self.target_system = msg.get_srcSystem()
                self.personality = personality
                self.mode = mode_name(personality, msg.custom_mode)
                self.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
                self.last_heartbeat_s = now
                self._cond.notify_all()
            l0.write_many({"mode": self.mode, "armed": self.armed}, self.writer, now)
        elif kind == "LOCAL_POSITION_NED":
            ned = np.array([msg.x, msg.y, msg.z], dtype=float)
            vned = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
            if not (np.isfinite(ned).all() and np.isfinite(vned).all()):
                return
            tel = VehicleTelemetry(self.frame.local_ned_to_world(ned), self.frame.velocity_ned_to_world(vned), now,
                                   int(msg.time_boot_ms))
            with self._cond:
                self.telemetry = tel
                self._cond.notify_all()
            l0.write_many({"position_m": tel.position_m, "velocity_mps": tel.velocity_mps}, self.writer, now)
            if self.on_telemetry is not None:
                self.on_telemetry(tel)
        elif kind == "ATTITUDE":
            rpy = np.array([msg.roll, msg.pitch, msg.yaw], dtype=float)
            if np.isfinite(rpy).all():
                l0.write("attitude_rpy_rad", rpy, self.writer, now)
        elif kind == "SYS_STATUS":
            if 0 <= msg.battery_remaining <= 100:
                l0.write("battery_fraction", msg.battery_remaining / 100.0, self.writer, now)
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
            l0.write("landed_state", int(msg.landed_state), self.writer, now)
        elif kind == "COMMAND_ACK":
            with self._cond:
                self._acks[msg.command] = (msg.result, int(getattr(msg, "result_param2", 0) or 0))
                self._cond.notify_all()

    # --- commands ---------------------------------------------------------------------------
    def command(self, command: int, *params: float) -> int:
        """COMMAND_LONG with retries; returns MAV_RESULT_ACCEPTED or raises."""
        return self.command_reply(command, *params)[0]

    def command_reply(self, command: int, *params: float,
                      fresh: Callable[[int, int], bool] | None = None) -> tuple[int, int]:
        """`command`, returning (MAV_RESULT_ACCEPTED, the ack's ``result_param2``). ``fresh(result,
        param2)`` False marks an ack as a late answer to an earlier try or command: it is skipped."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        target = self.target_system or 1
        for confirmation in range(self.retries + 1):
            with self._cond:
                self._acks.pop(command, None)
            self.link.send(M.MAVLink_command_long_message(target, self.target_component, command,
                                                          confirmation, *p))
            deadline = time.monotonic() + self.ack_timeout_s
            reply = None
            with self._cond:
                while reply is None and time.monotonic() < deadline:
                    if command not in self._acks:
                        self._cond.wait(deadline - time.monotonic())
                        continue
                    reply = self._acks.pop(command)
                    if fresh is not None and not fresh(*reply):
                        reply = None
            if reply is None:
                continue
            result, param2 = reply
            if result == M.MAV_RESULT_IN_PROGRESS:
                continue
            if result != M.MAV_RESULT_ACCEPTED:
                raise CommandRejectedError(command, result)
            return result, param2
        raise CommandTimeoutError(f"command {command}: no COMMAND_ACK after {self.retries + 1} tries")

    def lockstep_step(self, flight_s: float, timeout_s: float = 5.0) -> VehicleTelemetry:
        """Fly a lockstep vehicle ``flight_s`` seconds (0: just take its clock) with the current setpoint;
        returns its telemetry at the clock reached. A vehicle without lockstep refuses (UNSUPPORTED).
        Take the clock (``lockstep_step(0.0)``) before changing the setpoint: until then the vehicle
        flies any setpoint it receives on wall time."""
        if not (math.isfinite(flight_s) and flight_s >= 0):
            raise bridge_error("lockstep flight_s", flight_s, "a finite number >= 0 (seconds)")
        self._lockstep_seq = (self._lockstep_seq + 1) % (1 << 24)  # float32-exact in param2
        self._send_setpoint()  # the step flies this setpoint, and the vehicle-time stream stays live
        last = self._lockstep_clock_ms
        step_ms = flight_s * 1000.0

        def fresh(result: int, clock_ms: int) -> bool:  # a retried earlier step's second ack is stale
            if result != M.MAV_RESULT_ACCEPTED or last is None:
                return True
            return clock_ms > last if step_ms > 0 else clock_ms >= last

        try:
            _, clock_ms = self.command_reply(LOCKSTEP_COMMAND, round(flight_s * 1e6), self._lockstep_seq,
                                             fresh=fresh)
        except CommandRejectedError as err:
            if err.result == M.MAV_RESULT_UNSUPPORTED:
                raise BridgeError("lockstep: the vehicle does not support lockstep steps (start our emulator "
                                  "with --lockstep; real autopilots run on wall time)") from err
            raise BridgeError(f"lockstep: the vehicle refused a {flight_s} s step ({RESULT_NAMES.get(err.result)}): "
                              "not a whole number of its physics steps? (emulator --physics-hz)") from err
        if last is not None and abs(clock_ms - last - step_ms) > 1.0:
            self.lockstep_clock_jumps += 1  # released in between (the vehicle flew on wall time)
        self._lockstep_clock_ms = clock_ms
        self._wait_until(lambda: self.telemetry is not None and self.telemetry.time_boot_ms >= clock_ms, timeout_s,
                         f"lockstep: no telemetry at the vehicle clock {clock_ms} ms")
        assert self.telemetry is not None
        return self.telemetry

    def lockstep_release(self) -> None:
        """The vehicle's clock back to wall time (before landing at the end of a lockstep mission)."""
        self.command(LOCKSTEP_COMMAND, LOCKSTEP_RELEASE, 0.0)
        self._lockstep_clock_ms = None

    def set_mode(self, name: str) -> None:
        self._need_personality()
        self.command(M.MAV_CMD_DO_SET_MODE, *set_mode_params(self.personality, name))

    def arm(self) -> None:
        self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    def disarm(self, force: bool = False) -> None:
        self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0 if force else 0.0)

    def request_message_interval(self, message_id: int, rate_hz: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL: ``rate_hz`` > 0, or 0 to stop the stream."""
        interval = -1.0 if rate_hz <= 0 else 1e6 / rate_hz
        self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, float(message_id), interval)

    def request_mode(self, name: str) -> None:
        """DO_SET_MODE sent once, not waited for (its ack lands in ``last_ack``)."""
        self._need_personality()
        p = [*set_mode_params(self.personality, name), 0.0, 0.0, 0.0, 0.0]
        self.link.send(M.MAVLink_command_long_message(self.target_system or 1, self.target_component,
                                                      M.MAV_CMD_DO_SET_MODE, 0, *p))

    def last_ack(self, command: int) -> int | None:
        """The result of the last COMMAND_ACK for ``command`` not yet taken by a waiting command."""
        with self._cond:
            got = self._acks.get(command)
        return None if got is None else got[0]

    def in_air(self) -> bool:
        """Armed and flying, as the vehicle reports it (EXTENDED_SYS_STATE, else height above home)."""
        if not self.armed:
            return False
        if self.landed_state in (M.MAV_LANDED_STATE_IN_AIR, M.MAV_LANDED_STATE_TAKEOFF, M.MAV_LANDED_STATE_LANDING):
            return True
        if self.landed_state == M.MAV_LANDED_STATE_ON_GROUND:
            return False
        tel = self.telemetry
        return tel is not None and float(tel.position_m[2] - self.frame.home_world_m[2]) > 0.3

    def takeoff(self, altitude_m: float, timeout_s: float = 30.0, stop: Callable[[], bool] | None = None) -> None:
        """Arm and climb to ``altitude_m`` above home, then hand over to external control
        (PX4: AUTO_TAKEOFF then OFFBOARD with the stream already running; ArduPilot: GUIDED).
        ``stop()`` True ends the wait for the climb (a signal): `BridgeError`."""
        self._need_personality()
        if self.personality == "ardupilot":
            self.set_mode("GUIDED")
            self.arm()
            self.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, altitude_m)
        else:
            self.arm()
            self.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, altitude_m)
        deadline = time.monotonic() + timeout_s
        while True:
            tel = self.telemetry
            height = None if tel is None else tel.position_m[2] - self.frame.home_world_m[2]
            if height is not None and abs(height - altitude_m) < 0.2:
                break
            if time.monotonic() > deadline:
                raise CommandTimeoutError(f"takeoff: not at {altitude_m} m after {timeout_s} s (at {height})")
            if stop is not None and stop():
                raise BridgeError("takeoff: stopped (a signal) before the climb ended")
            time.sleep(0.02)
        self.start_external_control()

    def start_external_control(self, proof_s: float = 1.2) -> None:
        """Stream the current position, then enter OFFBOARD (PX4) or stay in GUIDED (ArduPilot)."""
        self._need_personality()
        tel = self.telemetry
        if self._setpoint is None and tel is not None:
            self._setpoint = ("position", self.guard.position(tel.position_m))
        self._streaming = True
        if self.personality == "px4":
            time.sleep(proof_s)  # PX4 wants the stream for > 1 s before offboard
        if self.mode != EXTERNAL_MODE[self.personality]:
            self.set_mode(EXTERNAL_MODE[self.personality])

    def hold(self) -> None:
        """Hold position in the autopilot's own hold mode (the failsafe)."""
        self._need_personality()
        self._streaming = False
        self.set_mode(HOLD_MODE[self.personality])

    def land(self) -> None:
        self._need_personality()
        self._streaming = False
        self.set_mode(LAND_MODE[self.personality])

    def set_position_target(self, position_world_m) -> None:
        setpoint = ("position", self.guard.position(position_world_m))
        with self._setpoint_lock:
            self._setpoint = setpoint
            self._send_setpoint()

    def set_velocity_target(self, velocity_world_mps) -> None:
        pos = None if self.telemetry is None else self.telemetry.position_m
        setpoint = ("velocity", self.guard.velocity(velocity_world_mps, pos))
        with self._setpoint_lock:
            self._setpoint = setpoint
            self._send_setpoint()

    def stop_streaming(self) -> None:
        self._streaming = False

    def resume_streaming(self) -> None:
        """Stream again, from the position the vehicle holds now (before asking for external control)."""
        tel = self.telemetry
        if tel is not None:
            with self._setpoint_lock:
                self._setpoint = ("position", self.guard.position(tel.position_m))
        self._streaming = True

    def _send_setpoint(self) -> None:
        """Send the current setpoint. Under the setpoint lock (re-entrant): the stream thread can
        never send an older setpoint after a newer one (the vehicle would fly the old one)."""
        with self._setpoint_lock:
            self._send_setpoint_locked()

    def _send_setpoint_locked(self) -> None:
        sp = self._setpoint
        if sp is None:
            return
        kind, value = sp
        t = int(time.monotonic() * 1000) & 0xFFFFFFFF
        target = self.target_system or 1
        if kind == "position":
            ned = self.frame.world_to_local_ned(value)
            msg = M.MAVLink_set_position_target_local_ned_message(
                t, target, self.target_component, M.MAV_FRAME_LOCAL_NED, TYPE_MASK_POSITION,
                *ned.astype(float), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        else:
            vned = self.frame.velocity_world_to_ned(value)
            msg = M.MAVLink_set_position_target_local_ned_message(
                t, target, self.target_component, M.MAV_FRAME_LOCAL_NED, TYPE_MASK_VELOCITY,
                0.0, 0.0, 0.0, *vned.astype(float), 0.0, 0.0, 0.0, 0.0, 0.0)
        self.link.send(msg)
        self.setpoints_sent += 1

    def _need_personality(self) -> None:
        if self.personality is None:
            raise BridgeError("motion driver: no autopilot HEARTBEAT yet; call connect() first")
