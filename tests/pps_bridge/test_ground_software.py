"""Standard ground software treats an emulated vehicle as the autopilot it emulates: MAVSDK
(skipped where the ``mavsdk`` package is not installed) connects, names the autopilot, arms, takes
off, holds and lands with its own PX4 / ArduPilot logic."""

from __future__ import annotations

import time

import pytest

from pps_bridge.emulator import EmulatorConfig, EmulatorThread
from pps_bridge.swarm import free_base_port


def _until(pred, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not pred():
        time.sleep(0.05)
    return pred()


@pytest.mark.parametrize("personality, autopilot", [("px4", 1), ("ardupilot", 2)])
def test_mavsdk_flies_an_emulated_vehicle(personality, autopilot):
    mavsdk = pytest.importorskip("mavsdk")
    if not hasattr(mavsdk, "Mavsdk"):
        pytest.skip("needs the native MAVSDK binding (mavsdk >= 4)")
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.telemetry import Telemetry

    port = free_base_port(span=2)
    emu = EmulatorThread(EmulatorConfig(index=0, personality=personality, speed=8.0), port).start()
    m = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
    try:
        m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = m.first_autopilot(10.0)
        assert system is not None
        assert int(system.autopilot_type()) == autopilot  # MAVSDK's Autopilot enum: 1 PX4, 2 ArduPilot
        tel, act = Telemetry(system), Action(system)
        act.arm()
        act.set_takeoff_altitude(2.0)
        act.takeoff()
        assert _until(lambda: -tel.position_velocity_ned().position.down_m > 1.8, 10.0)
        assert _until(tel.in_air, 3.0)  # from EXTENDED_SYS_STATE, a 1 Hz stream
        act.hold()
        assert _until(lambda: emu.emulator.mode in ("LOITER", "BRAKE", "POSHOLD"), 3.0), emu.emulator.mode
        act.land()
        assert _until(lambda: not tel.in_air(), 15.0)
        assert emu.emulator.landed and emu.emulator.mode == "LAND"
    finally:
        m.destroy()
        emu.stop()
