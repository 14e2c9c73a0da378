"""MAVSDK (the native ``mavsdk`` >= 4 binding; skipped where it is not installed) against the emulator:
health, missions (upload, start, abort by hold, resume, finish), goto, geofence upload/clear,
offboard velocity in NED and body frames, and RTL, on both personalities where MAVSDK supports them.
Outcomes are read off the emulated vehicle (its state, in vehicle time) with generous wall timeouts.
The longer flights are marked slow (`pytest -m slow`); health, geofence and a goto run by default."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from pps_bridge.emulator import EmulatorConfig, EmulatorThread
from pps_bridge.swarm import free_base_port

mavsdk = pytest.importorskip("mavsdk")
if not hasattr(mavsdk, "Mavsdk"):
    pytest.skip("needs the native MAVSDK binding (mavsdk >= 4)", allow_module_level=True)

NAN = math.nan


def _until(pred, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.05)
    return bool(pred())


@pytest.fixture
def connected():
    made = []

    def connect(personality: str, **config):
        port = free_base_port(span=2)
        config.setdefault("speed", 4.0)
        emu = EmulatorThread(EmulatorConfig(index=0, personality=personality, **config), port).start()
        m = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
        made.append((m, emu))
        m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = m.first_autopilot(10.0)
        assert system is not None
        return system, emu.emulator

    yield connect
    for m, emu in made:
        m.destroy()
        emu.stop()


def _airborne(system, vehicle, altitude_m: float = 2.0):
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.telemetry import Telemetry

    act, tel = Action(system), Telemetry(system)
    assert _until(tel.health_all_ok, 10.0)
    act.set_takeoff_altitude(altitude_m)
    act.arm()
    act.takeoff()
    assert _until(lambda: not vehicle.landed and vehicle.takeoff_alt_m is None, 20.0)
    return act, tel


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_health_all_ok_and_a_3d_fix(connected, personality):
    from mavsdk.plugins.telemetry import Telemetry

    system, vehicle = connected(personality)
    tel = Telemetry(system)
    assert _until(tel.health_all_ok, 10.0)
    health = tel.health()
    assert health.is_global_position_ok and health.is_home_position_ok and health.is_local_position_ok
    position = tel.position()
    assert position.latitude_deg == pytest.approx(vehicle.config.home_lat_deg, abs=1e-5)


@pytest.mark.slow
def test_px4_mission_upload_start_pause_resume_finish(connected):
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan

    system, vehicle = connected("px4", speed=6.0)
    geo = vehicle.geo

    def item(east, north, alt):
        lat, lon, _ = geo.to_global(np.array([east, north, 0.0]))
        return MissionItem(lat, lon, alt, NAN, False, NAN, NAN, MissionItem.CameraAction.NONE, NAN, NAN, 0.3, NAN,
                           NAN, MissionItem.VehicleAction.NONE)

    mission = Mission(system)
    mission.upload_mission(MissionPlan([item(0, 0, 2.5), item(3, 0, 2.5), item(3, 3, 3.0), item(0, 3, 3.0)]))
    assert len(vehicle.mission_items()) == 4
    got = mission.download_mission().mission_items
    assert [round(it.relative_altitude_m, 2) for it in got] == [2.5, 2.5, 3.0, 3.0]

    act = Action(system)
    act.arm()
    mission.start_mission()
    assert _until(lambda: vehicle.mode == "MISSION" and vehicle.mission_current >= 2, 30.0)
    mission.pause_mission()  # Hold: the mission is aborted where it is
    assert _until(lambda: vehicle.mode == "LOITER", 5.0)
    paused = vehicle.mission_current
    time.sleep(0.5)
    assert vehicle.mission_current == paused and vehicle.mission_state() == 4  # MISSION_STATE_PAUSED
    mission.start_mission()
    assert _until(mission.is_mission_finished, 60.0)
    np.testing.assert_allclose(vehicle.position_m[:2], [0.0, 3.0], atol=0.35)
    mission.clear_mission()
    assert vehicle.mission_items() == []


@pytest.mark.parametrize("personality", ["px4", pytest.param("ardupilot", marks=pytest.mark.slow)])
def test_goto_location(connected, personality):
    system, vehicle = connected(personality)
    act, _tel = _airborne(system, vehicle)
    lat, lon, alt = vehicle.geo.to_global(np.array([-3.0, 2.0, 3.0]))
    act.goto_location(lat, lon, alt, 90.0)
    assert _until(lambda: np.linalg.norm(vehicle.position_m - [-3.0, 2.0, 3.0]) < 0.1, 30.0), vehicle.position_m
    assert vehicle.yaw_rad == pytest.approx(math.pi / 2, abs=0.02)


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_geofence_upload_and_clear(connected, personality):
    from mavsdk.plugins.geofence.geofence import FenceType, Geofence, GeofenceData, Point, Polygon

    system, vehicle = connected(personality)
    fence = Geofence(system)
    corners = [vehicle.geo.to_global(np.array([e, n, 0.0]))[:2] for e, n in ((-5, -5), (5, -5), (5, 5), (-5, 5))]
    fence.upload_geofence(GeofenceData([Polygon([Point(*c) for c in corners], FenceType.INCLUSION)], []))
    assert not vehicle.fence.empty and vehicle.fence.contains([0, 0]) and not vehicle.fence.contains([6, 0])
    got = fence.download_geofence()
    assert len(got.polygons) == 1 and len(got.polygons[0].points) == 4
    fence.clear_geofence()
    assert vehicle.fence.empty


@pytest.mark.slow
@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_offboard_velocity_ned_and_body(connected, personality):
    from mavsdk.plugins.offboard import Offboard, VelocityBodyYawspeed, VelocityNedYaw

    system, vehicle = connected(personality)
    _airborne(system, vehicle)
    off = Offboard(system)
    off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 90.0))  # face east; MAVSDK streams it at 20 Hz
    time.sleep(1.3)  # the emulated PX4 takes OFFBOARD after > 2 Hz of setpoints for 1 s (see the docs)
    off.start()
    assert _until(lambda: vehicle.mode in ("OFFBOARD", "GUIDED"), 5.0)
    assert _until(lambda: abs(vehicle.yaw_rad - math.pi / 2) < 0.02, 10.0)
    start = vehicle.position_m.copy()
    off.set_velocity_ned(VelocityNedYaw(0.8, 0.0, 0.0, 90.0))  # north
    assert _until(lambda: vehicle.position_m[1] - start[1] > 1.5, 10.0)
    assert abs(vehicle.position_m[0] - start[0]) < 0.15
    start = vehicle.position_m.copy()
    off.set_velocity_body(VelocityBodyYawspeed(0.8, 0.0, 0.0, 0.0))  # forward: the nose points east
    assert _until(lambda: vehicle.position_m[0] - start[0] > 1.5, 10.0)
    assert abs(vehicle.position_m[1] - start[1]) < 0.3
    off.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
    off.stop()


@pytest.mark.slow
@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_return_to_launch_lands_at_home_and_disarms(connected, personality):
    system, vehicle = connected(personality, rtl_altitude_m=3.5, speed=10.0)
    act, tel = _airborne(system, vehicle)
    lat, lon, alt = vehicle.geo.to_global(np.array([3.0, 3.0, 2.0]))
    act.goto_location(lat, lon, alt, 0.0)
    assert _until(lambda: np.linalg.norm(vehicle.position_m - [3.0, 3.0, 2.0]) < 0.15, 30.0)
    act.return_to_launch()
    assert _until(lambda: vehicle.mode == "RTL", 5.0)
    assert _until(lambda: vehicle.landed, 60.0)
    np.testing.assert_allclose(vehicle.position_m, [0.0, 0.0, 0.0], atol=0.35)
    assert _until(lambda: not tel.armed(), 10.0)
