"""The emulator answers every command, refuses what it cannot fly, and never lets bad input
(NaN parameters, out-of-range parameters, partial frames, setpoints under the ground) change its
behaviour silently. Ground station: pymavlink over loopback (`Bench`)."""

from __future__ import annotations

import math
import socket
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

M = mavlink2
NAN = math.nan


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_every_command_is_acked_nan_denied_unknown_unsupported(bench_factory, personality):
    b = bench_factory(personality)
    assert b.command(M.MAV_CMD_DO_SET_MODE, NAN, 4, 3) == M.MAV_RESULT_DENIED
    assert b.command(M.MAV_CMD_DO_SET_MODE, 1, NAN, 3) == M.MAV_RESULT_DENIED
    assert b.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, NAN) == M.MAV_RESULT_DENIED
    assert b.command(M.MAV_CMD_REQUEST_MESSAGE, NAN) == M.MAV_RESULT_DENIED
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, NAN) == M.MAV_RESULT_DENIED
    assert b.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, NAN) == M.MAV_RESULT_DENIED
    assert b.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, NAN) == M.MAV_RESULT_DENIED
    assert b.command(M.MAV_CMD_CONDITION_YAW, NAN) == M.MAV_RESULT_DENIED
    assert b.command(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, NAN, NAN, NAN) == M.MAV_RESULT_DENIED
    assert b.command(12345) == M.MAV_RESULT_UNSUPPORTED
    assert b.command(M.MAV_CMD_DO_SET_SERVO, 1, 1500) == M.MAV_RESULT_UNSUPPORTED
    mark = len(b.inbox)
    assert b.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) == M.MAV_RESULT_ACCEPTED
    assert b.wait_for("HOME_POSITION", since=mark) is not None
    assert b.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE) == M.MAV_RESULT_ACCEPTED
    assert b.wait_for("MESSAGE_INTERVAL", since=mark).interval_us == 100_000  # 10 Hz
    # the vehicle did nothing on any of them
    assert not b.emu.armed and b.emu.landed


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_takeoff_altitude_must_be_finite_and_under_the_ceiling(bench_factory, personality):
    b = bench_factory(personality, ceiling_m=50.0)
    if personality == "ardupilot":
        assert b.set_mode("GUIDED") == M.MAV_RESULT_ACCEPTED
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    for bad in (math.inf, -math.inf, -3.0, 0.0, 51.0, 1e9):
        assert b.command(M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, bad) == M.MAV_RESULT_DENIED, bad
    assert b.emu.landed and b.emu.takeoff_alt_m is None
    assert any("Takeoff denied" in text for _, text in b.emu.statustexts)
    if personality == "px4":  # PX4: no altitude (NaN) means MIS_TAKEOFF_ALT
        assert b.command(M.MAV_CMD_NAV_TAKEOFF, *[NAN] * 7) == M.MAV_RESULT_ACCEPTED
        assert b.emu.takeoff_alt_m == pytest.approx(2.5)
    else:
        assert b.command(M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, NAN) == M.MAV_RESULT_DENIED
        assert b.command(M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 3.0) == M.MAV_RESULT_ACCEPTED


def test_a_partial_frame_leaves_the_next_commands_answered(bench_factory):
    b = bench_factory()
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        emulator_address = b.emu.link.sock.getsockname()
        good = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                              M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        frame = good.pack(M.MAVLink(None, srcSystem=255, srcComponent=190))
        for junk in (frame[:10], b"\xfd\x40" + bytes(8), b"\xfe\x21\x00", frame[:-3]):
            raw.sendto(junk, emulator_address)
            for _ in range(3):  # each of the next commands is answered
                assert b.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == \
                    M.MAV_RESULT_ACCEPTED, junk
    finally:
        raw.close()
    assert b.emu.link.bad_packets >= 4


@pytest.mark.parametrize("personality, name, bad, good", [
    ("px4", "COM_OF_LOSS_T", (-5.0, 1e9, math.inf, NAN), 2.0),
    ("px4", "GF_ACTION", (4.0, 2.5, 9.0), 3.0),
    ("ardupilot", "GUID_TIMEOUT", (0.0, -1.0, 60.0), 1.0),
    ("ardupilot", "RTL_ALT", (100.0, 1e7), 500.0),
    ("px4", "COM_DL_LOSS_T", (4.0, 301.0, 7.5, NAN), 6.0),
    ("px4", "NAV_DLL_ACT", (4.0, -1.0, 1.5), 3.0),
    ("ardupilot", "FS_GCS_TIMEOUT", (1.0, 121.0, math.inf), 3.0),
    ("ardupilot", "FS_GCS_ENABLE", (2.0, 3.0, 6.0), 5.0),
])
def test_parameter_sets_out_of_range_are_refused_with_the_kept_value(bench_factory, personality, name, bad, good):
    b = bench_factory(personality)
    before = b.emu.params[name]
    for value in bad:
        mark = len(b.inbox)
        b.send(M.MAVLink_param_set_message(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))
        answer = b.wait_for("PARAM_VALUE", lambda m: m.param_id == name, since=mark)
        assert answer is not None and answer.param_value == pytest.approx(before), value
        assert b.emu.params[name] == before
    assert any(name in text and "refused" in text for _, text in b.emu.statustexts)
    mark = len(b.inbox)
    b.send(M.MAVLink_param_set_message(1, 1, name.encode(), good, M.MAV_PARAM_TYPE_REAL32))
    assert b.wait_for("PARAM_VALUE", lambda m: m.param_id == name, since=mark).param_value == pytest.approx(good)
    if name == "COM_OF_LOSS_T":
        assert b.emu.config.offboard_loss_timeout_s == good  # and it takes effect


def test_sim_speed_is_settable_and_read_only_counters_are_not(bench_factory):
    b = bench_factory()
    mark = len(b.inbox)
    b.send(M.MAVLink_param_set_message(1, 1, b"SIM_SPEED", 2.0, M.MAV_PARAM_TYPE_REAL32))
    assert b.wait_for("PARAM_VALUE", lambda m: m.param_id == "SIM_SPEED", since=mark).param_value == 2.0
    assert b.emu.config.speed == 2.0
    for name, value in (("SIM_SPEED", 0.0), ("SIM_SPEED", -1.0), ("SIM_SP_COUNT", 5.0)):
        mark = len(b.inbox)
        b.send(M.MAVLink_param_set_message(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))
        answer = b.wait_for("PARAM_VALUE", lambda m, n=name: m.param_id == n, since=mark)
        assert answer is not None and answer.param_value != value
    mark = len(b.inbox)
    b.send(M.MAVLink_param_request_list_message(1, 1))
    b.until(lambda: len(b.received("PARAM_VALUE", mark)) >= len(b.emu.params), wall_s=5)
    names = {m.param_id for m in b.received("PARAM_VALUE", mark)}
    assert {"SIM_SPEED", "COM_OF_LOSS_T", "RTL_RETURN_ALT", "GF_ACTION"} <= names


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_a_setpoint_under_the_ground_lands_on_it_never_below(bench_factory, personality):
    b = bench_factory(personality)
    b.takeoff(2.0)
    if personality == "px4":
        def sp():
            return M.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0DF8, 0.0, 0.0, 50.0, 0, 0, 0, 0, 0, 0, 0, 0)
        assert b.stream(sp, wall_s=1.3) and b.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED
    else:
        def sp():
            return M.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0DF8, 0.0, 0.0, 50.0, 0, 0, 0, 0, 0, 0, 0, 0)
    lowest = [math.inf]

    def landed():
        b.send(sp())
        lowest[0] = min(lowest[0], b.emu.position_m[2])
        return b.emu.landed

    assert b.until(landed, vehicle_s=20)
    assert lowest[0] >= 0.0 and b.emu.position_m[2] == 0.0
    mark = len(b.inbox)
    assert b.wait_for("EXTENDED_SYS_STATE", since=mark, wall_s=5).landed_state == M.MAV_LANDED_STATE_ON_GROUND
    assert b.wait_for("LOCAL_POSITION_NED", since=mark).z == pytest.approx(0.0, abs=1e-9)  # NED: on the ground
    assert b.until(lambda: not b.emu.armed, vehicle_s=1e9, wall_s=10)  # it disarms after landing


def test_timesync_system_time_gps_health_and_statustext(bench_factory):
    b = bench_factory(home_lat_deg=-35.363261, home_lon_deg=149.165230, home_alt_m=584.0)
    mark = len(b.inbox)
    b.send(M.MAVLink_timesync_message(0, 123456789))
    reply = b.wait_for("TIMESYNC", since=mark)
    assert reply.ts1 == 123456789 and reply.tc1 > 0
    b.send(M.MAVLink_timesync_message(5, 6))  # a reply from someone else: not answered
    b.step(20)
    assert len(b.received("TIMESYNC", mark)) == 1
    assert b.until(lambda: b.received("SYSTEM_TIME") and b.received("GPS_RAW_INT") and b.received("SYS_STATUS"),
                   vehicle_s=1e9, wall_s=5)
    assert abs(b.received("SYSTEM_TIME")[-1].time_unix_usec / 1e6 - time.time()) < 60
    gps = b.received("GPS_RAW_INT")[-1]
    assert gps.fix_type == M.GPS_FIX_TYPE_3D_FIX and gps.satellites_visible >= 10
    assert gps.lat / 1e7 == pytest.approx(-35.363261, abs=1e-6) and gps.lon / 1e7 == pytest.approx(149.16523, abs=1e-6)
    assert gps.alt == 584_000
    status = b.received("SYS_STATUS")[-1]
    needed = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
              | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_PREARM_CHECK)
    assert status.onboard_control_sensors_present & needed == needed
    assert status.onboard_control_sensors_health & needed == needed
    mark = len(b.inbox)
    assert b.set_mode("POSCTL") == M.MAV_RESULT_ACCEPTED
    assert b.wait_for("STATUSTEXT", lambda m: "POSCTL" in m.text, since=mark) is not None
