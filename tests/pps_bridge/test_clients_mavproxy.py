"""MAVProxy (skipped where it is not installed) drives the emulator as it drives a real autopilot:
GUIDED, arm, takeoff and land on ArduPilot; mode changes on PX4. MAVProxy runs as its own process
reading commands on stdin; outcomes are read off the vehicle and MAVProxy's own output."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest

from pps_bridge.emulator import EmulatorConfig, EmulatorThread
from pps_bridge.modes import set_mode_params
from pps_bridge.swarm import free_base_port

pytest.importorskip("MAVProxy")
pytestmark = pytest.mark.slow  # MAVProxy starts in ~10 s here: `pytest -m slow` runs these


def _until(pred, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.05)
    return bool(pred())


class MavProxy:
    """``mavproxy.py --master udpin:...`` with the mode, arm and cmdlong modules, fed on stdin."""

    def __init__(self, port: int, cwd) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{port}", "--nowait", "--mav20",
             "--default-modules=mode,arm,cmdlong", "--target-system=1"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=cwd)
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def say(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def saw(self, text: str) -> bool:
        return any(text in line for line in self.lines)

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


@pytest.fixture
def mavproxy_on(tmp_path):
    made = []

    def start(personality: str):
        port = free_base_port(span=2)
        emu = EmulatorThread(EmulatorConfig(personality=personality, speed=4.0), port).start()
        proxy = MavProxy(port, tmp_path)
        made.append((proxy, emu))
        assert _until(lambda: proxy.saw("Detected vehicle 1:1"), 30.0), proxy.lines
        return proxy, emu.emulator

    yield start
    for proxy, emu in made:
        proxy.close()
        emu.stop()


def test_mavproxy_guided_arm_takeoff_land_on_ardupilot(mavproxy_on):
    proxy, vehicle = mavproxy_on("ardupilot")
    proxy.say("mode GUIDED")
    assert _until(lambda: vehicle.mode == "GUIDED", 10.0), proxy.lines
    proxy.say("arm throttle")
    assert _until(lambda: vehicle.armed, 10.0), proxy.lines
    proxy.say("takeoff 3")
    assert _until(lambda: vehicle.position_m[2] > 2.8, 20.0), proxy.lines
    assert proxy.saw("NAV_TAKEOFF: ACCEPTED")
    proxy.say("mode LAND")
    assert _until(lambda: vehicle.landed, 20.0)
    assert _until(lambda: not vehicle.armed, 10.0)
    assert _until(lambda: proxy.saw("Landing detected") and proxy.saw("DISARMED"), 10.0), proxy.lines  # STATUSTEXT


def _px4_mode(proxy, name: str) -> None:
    """MAVProxy 1.8.75's ``mode NAME`` fails inside MAVProxy on PX4 (it hands pymavlink's PX4 mode
    tuple to COMMAND_LONG as one float); its ``long`` command sends the same DO_SET_MODE by hand."""
    base, main, sub = set_mode_params("px4", name)
    proxy.say(f"long DO_SET_MODE {base:g} {main:g} {sub:g}")


def test_mavproxy_changes_px4_modes(mavproxy_on):
    proxy, vehicle = mavproxy_on("px4")
    for mode in ("POSCTL", "ALTCTL", "LOITER"):
        _px4_mode(proxy, mode)
        assert _until(lambda m=mode: vehicle.mode == m, 10.0), (mode, proxy.lines)
    proxy.say("arm throttle")
    assert _until(lambda: vehicle.armed, 10.0), proxy.lines
    _px4_mode(proxy, "TAKEOFF")
    assert _until(lambda: not vehicle.landed and vehicle.mode == "LOITER", 20.0), proxy.lines  # takeoff, then Hold
    _px4_mode(proxy, "MISSION")  # no mission on board: refused, and MAVProxy is told why
    assert _until(lambda: proxy.saw("no mission"), 10.0), proxy.lines
    assert vehicle.mode == "LOITER"
    _px4_mode(proxy, "RTL")
    assert _until(lambda: vehicle.mode == "RTL", 10.0), proxy.lines
    _px4_mode(proxy, "LAND")
    assert _until(lambda: vehicle.landed, 30.0), proxy.lines
