"""Shared fixtures: an emulated vehicle in a thread and a motion driver talking to it over loopback."""

from __future__ import annotations

import numpy as np
import pytest

from pps_bridge.emulator import EmulatorConfig, EmulatorThread
from pps_bridge.frames import VehicleFrame
from pps_bridge.mavlink_link import udpin
from pps_bridge.motion_driver import MavlinkMotionDriver
from pps_bridge.safety import SetpointGuard


def make_pair(personality: str = "px4", emulator_link: dict | None = None, driver_link: dict | None = None,
              **config):
    link = udpin(("127.0.0.1", 0), source_system=1, source_component=191, **(driver_link or {}))
    port = link.local_address[1]
    emu = EmulatorThread(EmulatorConfig(personality=personality, **config), port, **(emulator_link or {})).start()
    guard = SetpointGuard(np.array([-50.0, -50.0, 0.0]), np.array([50.0, 50.0, 20.0]), max_speed_mps=2.0)
    driver = MavlinkMotionDriver(link, VehicleFrame(), guard, ack_timeout_s=0.3).start()
    return emu, driver


@pytest.fixture
def pair_factory():
    made = []

    def factory(*args, **kwargs):
        emu, driver = make_pair(*args, **kwargs)
        made.append((emu, driver))
        return emu, driver

    yield factory
    for emu, driver in made:
        driver.close()
        emu.stop()
