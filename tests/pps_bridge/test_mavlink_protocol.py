"""Protocol tests: the MAVLink driver against the vehicle emulator, both personalities."""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from pps_bridge import emulator as emulator_module
from pps_bridge.emulator import GUIDED_VELOCITY_TIMEOUT_S, PX4_OFFBOARD_LOSS_S
from pps_bridge.modes import custom_mode_of, mode_name, px4_custom_mode
from pps_bridge.motion_driver import CommandRejectedError, CommandTimeoutError

M = mavlink2


def wait_for(pred, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return False


def test_mode_numbers_match_the_autopilots():
    assert custom_mode_of("px4", "OFFBOARD") == 6 << 16
    assert custom_mode_of("px4", "LOITER") == (4 << 16) | (3 << 24)
    assert custom_mode_of("px4", "LAND") == px4_custom_mode(4, 6)
    assert custom_mode_of("ardupilot", "GUIDED") == 4 and custom_mode_of("ardupilot", "LAND") == 9
    assert mode_name("px4", (4 << 16) | (2 << 24)) == "TAKEOFF"
    assert mode_name("ardupilot", 5) == "LOITER"


@pytest.mark.parametrize("personality, autopilot", [("px4", M.MAV_AUTOPILOT_PX4),
                                                     ("ardupilot", M.MAV_AUTOPILOT_ARDUPILOTMEGA)])
def test_heartbeat_and_autopilot_version(pair_factory, personality, autopilot):
    _emu, driver = pair_factory(personality)
    assert driver.connect(5.0) == personality
    got = []
    driver.link.mav.set_callback(lambda m: got.append(m))
    driver.command(M.MAV_CMD_REQUEST_MESSAGE, float(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
    assert wait_for(lambda: any(m.get_type() == "AUTOPILOT_VERSION" for m in got))
    version = next(m for m in got if m.get_type() == "AUTOPILOT_VERSION")
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    assert wait_for(lambda: any(m.get_type() == "HEARTBEAT" for m in got), 3.0)
    hb = next(m for m in got if m.get_type() == "HEARTBEAT")
    assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == autopilot
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == M.MAV_COMP_ID_AUTOPILOT1
    assert hb.get_msgbuf()[0] == 0xFD and M.WIRE_PROTOCOL_VERSION == "2.0"  # MAVLink 2 framing
    for name in ("LOCAL_POSITION_NED", "ATTITUDE", "SYS_STATUS", "GLOBAL_POSITION_INT", "EXTENDED_SYS_STATE"):
        assert wait_for(lambda n=name: any(m.get_type() == n for m in got), 3.0), name
    # every command is acked, unknown ones as UNSUPPORTED
    with pytest.raises(CommandRejectedError) as err:
        driver.command(M.MAV_CMD_DO_FLIGHTTERMINATION, 1.0)
    assert err.value.result == M.MAV_RESULT_UNSUPPORTED


def test_px4_refuses_offboard_without_stream_then_leaves_it_when_stream_stops(pair_factory):
    emu_thread, driver = pair_factory("px4", speed=4.0)
    emu = emu_thread.emulator
    holds = []  # (vehicle time, last setpoint's vehicle time) when the vehicle leaves offboard by itself
    hold_here = emu._hold_here
    emu._hold_here = lambda mode: (holds.append((emu.now_s(), emu.setpoint_times[-1])), hold_here(mode))
    driver.connect(5.0)
    driver.arm()
    driver.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"), float("nan"), 1.5)
    assert wait_for(lambda: driver.mode == "TAKEOFF", 3.0)
    assert wait_for(lambda: driver.mode == "LOITER" and driver.telemetry.position_m[2] > 1.3, 10.0)
    # no setpoint stream yet: PX4 rejects offboard
    with pytest.raises(CommandRejectedError) as err:
        driver.set_mode("OFFBOARD")
    assert err.value.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    driver.start_external_control()
    assert wait_for(lambda: driver.mode == "OFFBOARD", 3.0)
    driver.set_position_target([2.0, 1.0, 2.0])
    assert wait_for(lambda: np.linalg.norm(driver.telemetry.position_m - [2.0, 1.0, 2.0]) < 0.2, 10.0)
    # stop the stream: after COM_OF_LOSS_T the vehicle leaves offboard and holds
    driver.stop_streaming()
    assert wait_for(lambda: driver.mode == "LOITER", 5.0)
    # not before the timeout, counted on the vehicle's clock from its last setpoint (not on the test's)
    assert len(holds) == 1 and holds[0][0] - holds[0][1] >= PX4_OFFBOARD_LOSS_S
    # land: AUTO_LAND, on the ground, then the autopilot disarms by itself
    driver.land()
    assert wait_for(lambda: driver.landed_state == M.MAV_LANDED_STATE_ON_GROUND and not driver.armed, 15.0)


def test_ardupilot_guided_velocity_times_out(pair_factory):
    _emu, driver = pair_factory("ardupilot", speed=4.0, guided_velocity_timeout_s=0.6)
    assert GUIDED_VELOCITY_TIMEOUT_S == 3.0  # ArduCopter's guided pos/vel timeout (the default)
    driver.connect(5.0)
    with pytest.raises(CommandRejectedError) as err:  # takeoff outside GUIDED / disarmed is denied
        driver.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1.5)
    assert err.value.result == M.MAV_RESULT_DENIED
    driver.takeoff(1.5)
    assert driver.mode == "GUIDED" and driver.armed
    with pytest.raises(CommandRejectedError):  # disarming in the air is denied
        driver.disarm()
    driver.stop_streaming()  # send one velocity command only
    x0 = driver.telemetry.position_m[0]
    driver.set_velocity_target([1.0, 0.0, 0.0])
    driver.stop_streaming()
    assert wait_for(lambda: driver.telemetry.velocity_mps[0] > 0.5, 3.0)
    assert wait_for(lambda: abs(driver.telemetry.velocity_mps[0]) < 0.05, 5.0)
    # it flew until the timeout, then stopped: 0.6 s at speed 4 is 2.4 s of flight at up to 1 m/s
    # (0.5 s of it accelerating at 2 m/s²), so ≥ 1.9 m; stopping at half the timeout flies < 1 m
    assert driver.telemetry.position_m[0] - x0 > 1.5
    x = driver.telemetry.position_m[0]
    time.sleep(0.4)
    assert abs(driver.telemetry.position_m[0] - x) < 0.1  # and holds
    driver.land()
    assert wait_for(lambda: driver.landed_state == M.MAV_LANDED_STATE_ON_GROUND, 15.0)


def test_arming_rules_and_message_interval(pair_factory):
    _emu, driver = pair_factory("ardupilot")
    driver.connect(5.0)
    driver.set_mode("LAND")
    with pytest.raises(CommandRejectedError) as err:
        driver.arm()  # ArduCopter does not arm in LAND
    assert err.value.result == M.MAV_RESULT_DENIED
    driver.set_mode("LOITER")
    assert wait_for(lambda: driver.mode == "LOITER", 3.0)
    driver.arm()
    assert wait_for(lambda: driver.armed, 3.0)
    driver.disarm()
    assert wait_for(lambda: not driver.armed, 3.0)
    got = []
    driver.link.mav.set_callback(lambda m: got.append(m.get_type()))
    driver.request_message_interval(M.MAVLINK_MSG_ID_ATTITUDE, 50.0)
    assert _emu.emulator.streams_hz[M.MAVLINK_MSG_ID_ATTITUDE] == 50.0  # acked: the stream's rate is set
    assert wait_for(lambda: got.count("ATTITUDE") >= 5, 5.0)  # and it streams (its rate: the next test)
    with pytest.raises(CommandRejectedError):
        driver.request_message_interval(99999 % 65536, 1.0)


class _SentLink:
    """A link that keeps what the emulator sends and receives nothing."""

    def __init__(self) -> None:
        self.sent: list = []

    def send(self, msg) -> None:
        self.sent.append(msg)

    def recv(self, timeout_s: float = 0.0) -> list:
        return []

    def close(self) -> None:
        pass


def test_a_stream_runs_at_the_interval_set_on_the_emulators_clock(monkeypatch):
    """The stream schedule against a simulated clock (1 ms ticks): 10 Hz by default, 50 Hz once
    SET_MESSAGE_INTERVAL asks for 20 000 µs, off for -1 (no dependence on how fast the machine is)."""
    clock = {"s": 1000.0}
    monkeypatch.setattr(emulator_module, "time", SimpleNamespace(monotonic=lambda: clock["s"], sleep=time.sleep,
                                                                 time=time.time))
    link = _SentLink()
    emu = emulator_module.VehicleEmulator(emulator_module.EmulatorConfig(), link)

    def attitudes_in(seconds: float) -> int:
        link.sent.clear()
        for _ in range(round(seconds * 1000)):
            clock["s"] += 0.001
            emu._send_due()
        return sum(1 for m in link.sent if m.get_type() == "ATTITUDE")

    attitudes_in(0.5)  # past the first sends of every stream
    assert attitudes_in(2.0) == 20
    emu.handle_command(M.MAV_CMD_SET_MESSAGE_INTERVAL, [float(M.MAVLINK_MSG_ID_ATTITUDE), 20_000.0, 0, 0, 0, 0, 0])
    attitudes_in(0.1)
    assert attitudes_in(2.0) == 100
    emu.handle_command(M.MAV_CMD_SET_MESSAGE_INTERVAL, [float(M.MAVLINK_MSG_ID_ATTITUDE), -1.0, 0, 0, 0, 0, 0])
    assert attitudes_in(1.0) == 0


def test_command_retries_survive_lost_packets(pair_factory):
    emu, driver = pair_factory("px4", rx_loss_prob=0.5, seed=3)
    driver.connect(5.0)
    driver.retries = 8
    for _ in range(5):
        driver.command(M.MAV_CMD_REQUEST_MESSAGE, float(M.MAVLINK_MSG_ID_HOME_POSITION))
    resent = [c for c, _ in emu.emulator.commands_seen]
    assert len(resent) >= 5


def test_no_ack_raises_timeout(pair_factory):
    _emu, driver = pair_factory("px4", rx_loss_prob=1.0)
    driver.connect(5.0)  # heartbeats still come out
    driver.retries = 1
    with pytest.raises(CommandTimeoutError, match="no COMMAND_ACK after 2 tries"):
        driver.arm()


def test_signing_required_rejects_unsigned_driver(pair_factory):
    key = bytes(range(32))
    _emu, driver = pair_factory("px4", emulator_link={"signing_key": key, "require_signing": True},
                               driver_link={"signing_key": key})
    driver.connect(5.0)
    driver.command(M.MAV_CMD_REQUEST_MESSAGE, float(M.MAVLINK_MSG_ID_HOME_POSITION))  # signed: accepted
    _emu2, unsigned = pair_factory("px4", emulator_link={"signing_key": key, "require_signing": True})
    unsigned.connect(5.0)
    unsigned.retries = 1
    with pytest.raises(CommandTimeoutError):
        unsigned.command(M.MAV_CMD_REQUEST_MESSAGE, float(M.MAVLINK_MSG_ID_HOME_POSITION))
