"""What the emulator flies for a ground station (pymavlink over loopback, `Bench`): body and offset
frames, attitude, goto (DO_REPOSITION), missions, geofences, RTL and pilot sticks, on both
personalities. Distances and times are the vehicle's (flight time), never the wall clock's."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from pps_bridge.emulation.geo import GeoOrigin

M = mavlink2
NAN = math.nan
VELOCITY_MASK = 0x0DC7  # use vx, vy, vz; ignore yaw and yaw rate
VELOCITY_YAW_MASK = 0x05C7  # use vx, vy, vz and yaw
POSITION_MASK = 0x0DF8


def _external(b, make_setpoint):
    """Into PX4 OFFBOARD (after a proof-of-life stream) or ArduCopter GUIDED, airborne at 2 m."""
    b.takeoff(2.0)
    if b.emu.personality == "px4":
        assert b.stream(make_setpoint, wall_s=1.3)
        assert b.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED
    assert b.emu.mode in ("OFFBOARD", "GUIDED")


def _setpoint(frame, mask, x=0.0, y=0.0, z=0.0, vx=0.0, vy=0.0, vz=0.0, yaw=0.0, yaw_rate=0.0):
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, x, y, z, vx, vy, vz, 0, 0, 0,
                                                           yaw, yaw_rate)


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_body_frame_velocity_turns_with_the_heading_and_attitude_follows(bench_factory, personality):
    b = bench_factory(personality)
    hold = b.emu.position_m.copy()

    def face_east():
        return _setpoint(M.MAV_FRAME_LOCAL_NED, 0x09F8, *(-hold[1], hold[0], -2.0), yaw=math.pi / 2)

    _external(b, face_east)
    assert b.until(lambda: (b.send(face_east()), abs(b.emu.yaw_rad - math.pi / 2) < 0.01)[1], vehicle_s=10)
    start = b.emu.position_m.copy()
    forward = _setpoint(M.MAV_FRAME_BODY_NED, 0x05C7 | (1 << 10), vx=1.0)  # 1 m/s forward, yaw rate 0
    pitches = []
    assert b.until(lambda: (b.send(forward), pitches.append(b.emu.attitude.pitch),
                            b.emu.position_m[0] - start[0] > 2.0)[2], vehicle_s=10)
    moved = b.emu.position_m - start
    assert abs(moved[1]) < 0.1 and abs(moved[2]) < 0.1  # east, not north: forward is where the nose points
    # accelerating forward at 2 m/s² the nose pitched down by about atan(2 / g); cruising, level again
    assert min(pitches) == pytest.approx(-math.atan(2.0 / 9.80665), abs=0.03) and abs(pitches[-1]) < 0.02
    mark = len(b.inbox)
    assert b.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_ATTITUDE) == M.MAV_RESULT_ACCEPTED
    assert b.wait_for("ATTITUDE", since=mark).yaw == pytest.approx(math.pi / 2, abs=0.01)  # the heading: east
    # LOCAL_OFFSET_NED: 2 m north of here, whatever the heading
    here = b.emu.position_m.copy()
    b.send(_setpoint(M.MAV_FRAME_LOCAL_OFFSET_NED, POSITION_MASK | (1 << 10) | (1 << 11), x=2.0))
    goal = here + np.array([0.0, 2.0, 0.0])
    b.until(lambda: np.linalg.norm(b.emu.position_m - goal) < 0.05 and np.linalg.norm(b.emu.velocity_mps) < 0.05,
            vehicle_s=15)
    np.testing.assert_allclose(b.emu.position_m, goal, atol=0.05)
    # BODY_OFFSET_NED position: 1 m to the right of the nose (east-facing: right is south)
    here = b.emu.position_m.copy()
    b.send(_setpoint(M.MAV_FRAME_BODY_OFFSET_NED, POSITION_MASK | (1 << 10) | (1 << 11), y=1.0))
    b.until(lambda: np.linalg.norm(b.emu.velocity_mps) < 0.02 and b.emu.position_m[1] < here[1] - 0.9,
            vehicle_s=15)
    np.testing.assert_allclose(b.emu.position_m, here + np.array([0.0, -1.0, 0.0]), atol=0.05)


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_goto_flies_to_the_global_position_and_refuses_nonsense(bench_factory, personality):
    b = bench_factory(personality)
    assert b.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, 47.4, 8.5, 10) == M.MAV_RESULT_DENIED  # on the ground
    b.takeoff(2.0)
    geo = GeoOrigin(b.emu.config.home_lat_deg, b.emu.config.home_lon_deg)
    lat, lon, _ = geo.to_global(np.array([3.0, -4.0, 0.0]))
    assert b.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, math.inf,
                     frame=M.MAV_FRAME_GLOBAL_INT) == M.MAV_RESULT_DENIED
    assert b.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, 500.0,
                     frame=M.MAV_FRAME_GLOBAL_INT) == M.MAV_RESULT_DENIED  # over the ceiling
    assert b.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, -20.0,
                     frame=M.MAV_FRAME_GLOBAL_INT) == M.MAV_RESULT_DENIED  # under the ground
    # what MAVSDK's goto_location sends: COMMAND_INT, GLOBAL_INT (AMSL), change-mode flag, speed NaN
    assert b.command(M.MAV_CMD_DO_REPOSITION, NAN, 1, NAN, math.radians(90), lat, lon, 3.0,
                     frame=M.MAV_FRAME_GLOBAL_INT) == M.MAV_RESULT_ACCEPTED
    assert b.emu.mode == ("LOITER" if personality == "px4" else "GUIDED")
    goal = np.array([3.0, -4.0, 3.0])
    assert b.until(lambda: np.linalg.norm(b.emu.position_m - goal) < 0.1 and np.linalg.norm(b.emu.velocity_mps)
                   < 0.05, vehicle_s=30)
    assert b.emu.yaw_rad == pytest.approx(math.pi / 2, abs=0.01)


def _upload(b, items, mission_type=M.MAV_MISSION_TYPE_MISSION):
    """Upload (seq, frame, command, p1..p4, lat, lon, alt) items the way a ground station does; the ack type."""
    mark = len(b.inbox)
    b.send(M.MAVLink_mission_count_message(1, 1, len(items), mission_type))
    answered: set[int] = set()

    def step():
        for req in b.received("MISSION_REQUEST_INT", mark):
            if req.seq not in answered and req.seq < len(items):
                answered.add(req.seq)
                frame, command, p1, p2, p3, p4, lat, lon, alt = items[req.seq]
                b.send(M.MAVLink_mission_item_int_message(1, 1, req.seq, frame, command, int(req.seq == 0), 1, p1, p2,
                                                          p3, p4, round(lat * 1e7), round(lon * 1e7), alt,
                                                          mission_type))
        return bool(b.received("MISSION_ACK", mark))

    assert b.until(step, vehicle_s=1e9, wall_s=10)
    return b.received("MISSION_ACK", mark)[0].type


def _download(b, mission_type=M.MAV_MISSION_TYPE_MISSION):
    mark = len(b.inbox)
    b.send(M.MAVLink_mission_request_list_message(1, 1, mission_type))
    count = b.wait_for("MISSION_COUNT", since=mark).count
    items = []
    for seq in range(count):
        mark = len(b.inbox)
        b.send(M.MAVLink_mission_request_int_message(1, 1, seq, mission_type))
        items.append(b.wait_for("MISSION_ITEM_INT", since=mark))
    b.send(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_ACCEPTED, mission_type))
    return items


def _wp(geo, east, north, alt, command=M.MAV_CMD_NAV_WAYPOINT, p1=0.0, p2=0.3):
    lat, lon, _ = geo.to_global(np.array([east, north, 0.0]))
    return (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, p1, p2, 0.0, NAN, lat, lon, alt)


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_mission_upload_download_start_abort_resume_and_clear(bench_factory, personality):
    b = bench_factory(personality)
    geo = b.emu.geo
    ap = personality == "ardupilot"
    items = ([_wp(geo, 0, 0, 0)] if ap else []) + [
        _wp(geo, 0, 0, 2.0, M.MAV_CMD_NAV_TAKEOFF), _wp(geo, 2.0, 0, 2.0), _wp(geo, 2.0, 2.0, 2.5),
        (M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, 1, 0.5, -1, 0, 0, 0, 0), _wp(geo, 0.0, 2.0, 2.5)]
    assert b.set_mode("AUTO" if ap else "MISSION") == M.MAV_RESULT_DENIED  # no mission yet
    assert _upload(b, items) == M.MAV_MISSION_ACCEPTED
    got = _download(b)
    assert [m.command for m in got] == [it[1] for it in items]
    assert got[2].x == round(items[2][6] * 1e7) and got[2].z == pytest.approx(items[2][8])
    # unsupported items are refused and the mission on board stays
    bad = [*items[:1], (M.MAV_FRAME_MISSION, M.MAV_CMD_DO_SET_SERVO, 1, 1500, 0, 0, 0, 0, 0)]
    assert _upload(b, bad) == M.MAV_MISSION_UNSUPPORTED
    assert _upload(b, [_wp(geo, 0, 0, 0), _wp(geo, 1, 1, 900.0)]) == M.MAV_MISSION_INVALID_PARAM7
    assert len(_download(b)) == len(items)
    # start: PX4 by mode on the ground; ArduCopter with MISSION_START
    if ap:
        assert b.set_mode("GUIDED") == M.MAV_RESULT_ACCEPTED
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    mark = len(b.inbox)
    if ap:
        assert b.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
    else:
        assert b.set_mode("MISSION") == M.MAV_RESULT_ACCEPTED
    first = 1 if ap else 0
    assert b.until(lambda: {m.seq for m in b.received("MISSION_ITEM_REACHED", mark)} >= {first, first + 1},
                   vehicle_s=30)
    assert abs(b.emu.position_m[0] - 2.0) < 0.35  # at the first waypoint
    # abort by a mode change: the vehicle holds; the mission resumes where it stopped
    assert b.set_mode("LOITER") == M.MAV_RESULT_ACCEPTED
    b.step(50)
    assert b.emu.mission_state() == M.MISSION_STATE_PAUSED
    paused_at = b.emu.mission_current
    assert paused_at == first + 2
    assert b.set_mode("AUTO" if ap else "MISSION") == M.MAV_RESULT_ACCEPTED
    last = len(items) - 1
    assert b.until(lambda: last in {m.seq for m in b.received("MISSION_ITEM_REACHED", mark)}, vehicle_s=60)
    np.testing.assert_allclose(b.emu.position_m[:2], [0.0, 2.0], atol=0.35)
    assert b.until(lambda: b.emu.mission_state() == M.MISSION_STATE_COMPLETE, vehicle_s=5)
    current = b.wait_for("MISSION_CURRENT", wall_s=3)
    assert current.total == len(items) and current.mission_state == M.MISSION_STATE_COMPLETE
    mark = len(b.inbox)
    b.send(M.MAVLink_mission_clear_all_message(1, 1, M.MAV_MISSION_TYPE_MISSION))
    assert b.wait_for("MISSION_ACK", since=mark).type == M.MAV_MISSION_ACCEPTED
    assert len(_download(b)) == (1 if ap else 0)  # ArduCopter keeps home as item 0


def test_a_stalled_upload_is_asked_again_then_given_up(bench_factory, monkeypatch):
    from pps_bridge.emulation import mission

    monkeypatch.setattr(mission, "REQUEST_RETRY_S", 0.1)
    b = bench_factory()
    mark = len(b.inbox)
    b.send(M.MAVLink_mission_count_message(1, 1, 3, M.MAV_MISSION_TYPE_MISSION))
    ack = b.wait_for("MISSION_ACK", since=mark, wall_s=5)
    assert ack.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert len(b.received("MISSION_REQUEST_INT", mark)) == 1 + mission.REQUEST_RETRIES


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_geofence_upload_refuses_targets_outside_and_breach_acts(bench_factory, personality):
    b = bench_factory(personality)
    geo = b.emu.geo
    square = [(M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, 4, 0, 0, 0,
               *geo.to_global(np.array([e, n, 0.0]))[:2], 0) for e, n in ((-5, -5), (5, -5), (5, 5), (-5, 5))]
    assert _upload(b, square[:3], M.MAV_MISSION_TYPE_FENCE) == M.MAV_MISSION_INVALID  # 4 announced, 3 sent
    assert _upload(b, square, M.MAV_MISSION_TYPE_FENCE) == M.MAV_MISSION_ACCEPTED
    assert len(_download(b, M.MAV_MISSION_TYPE_FENCE)) == 4
    if personality == "ardupilot":
        assert not b.emu.fence_active()  # ArduCopter: FENCE_ENABLE 0 by default
        assert b.command(M.MAV_CMD_DO_FENCE_ENABLE, 1) == M.MAV_RESULT_ACCEPTED
    assert b.emu.fence_active()
    b.takeoff(2.0)
    lat, lon, _ = geo.to_global(np.array([8.0, 0.0, 0.0]))
    assert b.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, 2.0,
                     frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) == M.MAV_RESULT_DENIED
    assert any("geofence" in text for _, text in b.emu.statustexts)

    def east():
        return _setpoint(M.MAV_FRAME_LOCAL_NED, VELOCITY_MASK, vy=1.0)  # NED: +y east

    if personality == "px4":
        assert b.stream(east, wall_s=1.3) and b.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED
    assert b.until(lambda: (b.send(east()), b.emu.fence_breached)[1], vehicle_s=20)
    b.step(100)
    assert b.emu.position_m[0] < 5.0  # it never left the fence
    assert b.emu.mode == ("LOITER" if personality == "px4" else "RTL")  # GF_ACTION hold, FENCE_ACTION RTL
    mark = len(b.inbox)
    b.send(M.MAVLink_mission_clear_all_message(1, 1, M.MAV_MISSION_TYPE_FENCE))
    assert b.wait_for("MISSION_ACK", since=mark).type == M.MAV_MISSION_ACCEPTED
    assert not b.emu.fence_active() and b.emu.fence.empty


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_rtl_climbs_flies_home_lands_and_disarms(bench_factory, personality):
    b = bench_factory(personality, rtl_altitude_m=4.0)
    b.takeoff(2.0)
    lat, lon, _ = b.emu.geo.to_global(np.array([-3.0, 4.0, 0.0]))
    assert b.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, 2.0,
                     frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) == M.MAV_RESULT_ACCEPTED
    assert b.until(lambda: np.linalg.norm(b.emu.position_m - [-3.0, 4.0, 2.0]) < 0.1, vehicle_s=30)
    assert b.set_mode("RTL") == M.MAV_RESULT_ACCEPTED
    top = [0.0]
    assert b.until(lambda: (top.__setitem__(0, max(top[0], b.emu.position_m[2])), b.emu.landed)[1], vehicle_s=60)
    assert top[0] == pytest.approx(4.0, abs=0.35)  # climbed to the return altitude first
    np.testing.assert_allclose(b.emu.position_m, [0.0, 0.0, 0.0], atol=0.35)  # home, on the ground
    assert b.until(lambda: not b.emu.armed, vehicle_s=1e9, wall_s=10)
    assert any("RTL" in text for _, text in b.emu.statustexts)


def _rc(roll=1500, pitch=1500, throttle=1500, yaw=1500):
    return M.MAVLink_rc_channels_override_message(1, 1, roll, pitch, throttle, yaw, 65535, 65535, 65535, 65535)


def test_ardupilot_rc_override_flies_loiter_and_lifts_off_on_throttle(bench_factory):
    b = bench_factory("ardupilot")
    assert b.set_mode("LOITER") == M.MAV_RESULT_ACCEPTED
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert b.until(lambda: (b.send(_rc(throttle=1900)), b.emu.position_m[2] > 1.5)[1], vehicle_s=15)
    start = b.emu.position_m.copy()
    assert b.until(lambda: (b.send(_rc(pitch=1100)), b.emu.position_m[1] - start[1] > 1.5)[1], vehicle_s=15)
    assert abs(b.emu.position_m[0] - start[0]) < 0.1  # pitch forward (low PWM), heading north: north
    b.send(_rc())  # centred: it stops and holds
    b.step(200)
    held = b.emu.position_m.copy()
    b.step(100)
    np.testing.assert_allclose(b.emu.position_m, held, atol=0.02)
    assert b.until(lambda: b.received("SYS_STATUS") and b.received("SYS_STATUS")[-1].onboard_control_sensors_health
                   & M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER, vehicle_s=1e9, wall_s=5)


def test_px4_sticks_take_an_auto_mode_over_into_position_control(bench_factory):
    b = bench_factory("px4")
    b.takeoff(2.0)
    assert b.emu.mode == "LOITER"
    b.send(_rc(roll=1550))  # within COM_RC_STICK_OV (30 %): no takeover
    b.step(10)
    assert b.emu.mode == "LOITER"
    mark = len(b.inbox)
    b.send(M.MAVLink_manual_control_message(1, 0, 800, 500, 0, 0))  # roll right 80 % (MANUAL_CONTROL)
    b.step(5)
    assert b.emu.mode == "POSCTL"
    assert b.wait_for("STATUSTEXT", lambda m: "Pilot took over" in m.text, since=mark) is not None
    start = b.emu.position_m.copy()
    assert b.until(lambda: (b.send(M.MAVLink_manual_control_message(1, 0, 800, 500, 0, 0)),
                            b.emu.position_m[0] - start[0] > 1.0)[1], vehicle_s=10)
