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


class Bench:
    """A ground station (pymavlink, over loopback) and one emulator stepped in this thread: each
    ``step`` flies ``dt_s`` of wall time times the emulator's speed, so flight is measured in vehicle
    time whatever the machine's load; protocol timeouts still count wall time."""

    def __init__(self, personality: str = "px4", **config) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink2

        from pps_bridge.emulator import VehicleEmulator
        from pps_bridge.mavlink_link import udpout

        self.M = mavlink2
        self.gcs = udpin(("127.0.0.1", 0), source_system=255, source_component=190)
        link = udpout(self.gcs.local_address, source_system=1, source_component=1)
        config.setdefault("speed", 4.0)
        self.emu = VehicleEmulator(EmulatorConfig(personality=personality, **config), link)
        self.inbox: list = []
        self.dt_s = 0.02
        self.step()

    def step(self, n: int = 1, *, pace_s: float = 0.002) -> None:
        import time

        for _ in range(n):
            time.sleep(pace_s)
            self.emu.tick(self.dt_s)
            self.inbox += self.gcs.recv(0.0)

    def send(self, msg) -> None:
        self.gcs.send(msg)

    def until(self, pred, *, vehicle_s: float = 30.0, wall_s: float = 60.0, pace_s: float = 0.002) -> bool:
        """Step until ``pred()`` (at most ``vehicle_s`` of flight time or ``wall_s`` of wall time)."""
        import time

        steps = int(vehicle_s / (self.dt_s * self.emu.config.speed)) + 1
        deadline = time.monotonic() + wall_s
        for _ in range(steps):
            if pred():
                return True
            if time.monotonic() > deadline:
                break
            self.step(pace_s=pace_s)
        return bool(pred())

    def received(self, kind: str, since: int = 0) -> list:
        return [m for m in self.inbox[since:] if m.get_type() == kind]

    def wait_for(self, kind: str, pred=lambda m: True, *, since: int | None = None, wall_s: float = 5.0):
        start = len(self.inbox) if since is None else since
        found: list = []
        self.until(lambda: bool(found.extend(m for m in self.received(kind, start) if pred(m)) or found),
                   vehicle_s=1e9, wall_s=wall_s)
        return found[0] if found else None

    def command(self, command: int, *params: float, frame: int | None = None) -> int | None:
        """Send COMMAND_LONG (or COMMAND_INT with ``frame``: params 5, 6 in degrees); the ack's result."""
        p = [*params, *[0.0] * (7 - len(params))]
        mark = len(self.inbox)
        if frame is None:
            self.send(self.M.MAVLink_command_long_message(1, 1, command, 0, *p))
        else:
            self.send(self.M.MAVLink_command_int_message(1, 1, frame, command, 0, 0, *p[:4], round(p[4] * 1e7),
                                                         round(p[5] * 1e7), p[6]))
        ack = self.wait_for("COMMAND_ACK", lambda m: m.command == command, since=mark)
        return None if ack is None else ack.result

    def set_mode(self, name: str) -> int | None:
        from pps_bridge.modes import set_mode_params

        return self.command(self.M.MAV_CMD_DO_SET_MODE, *set_mode_params(self.emu.personality, name))

    def takeoff(self, altitude_m: float = 2.0) -> None:
        M = self.M
        if self.emu.personality == "ardupilot":
            assert self.set_mode("GUIDED") == M.MAV_RESULT_ACCEPTED
        assert self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        result = self.command(M.MAV_CMD_NAV_TAKEOFF, *[0.0] * 6, altitude_m)
        assert result == M.MAV_RESULT_ACCEPTED, list(self.emu.statustexts)
        assert self.until(lambda: self.emu.takeoff_alt_m is None and not self.emu.landed, vehicle_s=30)

    def stream(self, msg_factory, *, wall_s: float, until=None) -> bool:
        """Send ``msg_factory()`` every step for up to ``wall_s`` of wall time (or until ``until()``)."""
        import time

        deadline = time.monotonic() + wall_s
        while time.monotonic() < deadline:
            self.send(msg_factory())
            self.step(pace_s=0.02)
            if until is not None and until():
                return True
        return until is None

    def close(self) -> None:
        self.emu.close()
        self.gcs.close()


@pytest.fixture
def bench_factory():
    made: list[Bench] = []

    def factory(personality: str = "px4", **config) -> Bench:
        bench = Bench(personality, **config)
        made.append(bench)
        return bench

    yield factory
    for bench in made:
        bench.close()
