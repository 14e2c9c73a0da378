"""The command lines: exit codes and errors that name the field; the emulator CLI serves a vehicle."""

from __future__ import annotations

import threading

import numpy as np

from pps_bridge.cli import emulate_main, main, node_main
from pps_bridge.frames import VehicleFrame
from pps_bridge.mavlink_link import udpin
from pps_bridge.motion_driver import MavlinkMotionDriver
from pps_bridge.safety import SetpointGuard
from pps_bridge.swarm import KEY_ENV, free_base_port


def test_node_cli_errors_name_the_field(monkeypatch, capsys):
    monkeypatch.delenv(KEY_ENV, raising=False)
    assert node_main(["--agent", "R1", "--connection", "none", "--controller", "best_response"]) == 2
    assert "swarm key" in capsys.readouterr().err
    monkeypatch.setenv(KEY_ENV, "ab" * 32)
    assert node_main(["--agent", "Z9", "--connection", "none", "--controller", "best_response"]) == 2
    assert "agent: got 'Z9'" in capsys.readouterr().err
    assert node_main(["--agent", "R1", "--connection", "none", "--controller", "nope"]) == 2
    assert "controller: got 'nope'" in capsys.readouterr().err
    assert node_main(["--agent", "R1", "--connection", "none", "--controller", "best_response",
                      "--peers", "127.0.0.1:9,nohost"]) == 2
    assert "peers: got" in capsys.readouterr().err
    assert main([]) == 2 and main(["fly"]) == 2


def test_emulate_cli_serves_a_vehicle_on_the_px4_port_convention():
    base = free_base_port(span=4)
    link = udpin(("127.0.0.1", base + 2), source_system=3, source_component=191)
    guard = SetpointGuard(np.array([-5.0, -5.0, 0.0]), np.array([5.0, 5.0, 5.0]), 1.0)
    driver = MavlinkMotionDriver(link, VehicleFrame(), guard).start()
    code = []
    t = threading.Thread(target=lambda: code.append(emulate_main(
        ["--index", "2", "--personality", "mixed", "--base-port", str(base), "--duration", "3"])))
    t.start()
    try:
        assert driver.connect(5.0) == "px4"  # index 2 of a mixed swarm: PX4
        assert driver.target_system == 3
    finally:
        t.join(timeout=10)
        driver.close()
    assert code == [0]
