"""Fault injection on loopback: each fault and who holds, who lands, within how much vehicle time, and
what the operator log says.

In-process (default suite): a GCS taking the vehicle over with SET_MODE from its own pymavlink
connection, LOCAL_POSITION_NED switched off by that GCS (heartbeats still arriving), the vehicle
killed, the medium stopped then gone (and a medium that stalls on and off), a dead node dropped by the
medium, a companion restarted in flight, SIGTERM to a node process. Slow (``-m slow``): a node killed
in a 17-process swarm (its vehicle lands on its datalink-loss failsafe), SIGTERM to ``swarmcontrol-demo``.

The emulator's clock (``now_s()``, vehicle seconds since boot) measures how long a reaction took;
every wait is for an event, with a generous deadline.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from test_faults import KEY, OneNodeHarness

from pps_bridge import wire
from pps_bridge.emulator import EmulatorConfig, EmulatorThread
from pps_bridge.launch import NodeOptions, build_node, fly_to_start
from pps_bridge.medium import MediumConfig, RadioMedium
from pps_bridge.modes import custom_mode_of
from pps_bridge.safety import SAFE_HOLD, SAFE_LAND, SAFE_OK
from pps_bridge.supervisor import SAFE_PILOT
from pps_bridge.swarm import KEY_ENV, SwarmLaunch, free_base_port, run_swarm

M = mavlink2
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _gcs(emu: EmulatorThread):
    """A ground station's own MAVLink connection to the emulated vehicle (system 255)."""
    port = emu.emulator.link.local_address[1]
    return mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190,
                                      dialect="ardupilotmega")


def _wait(cond, timeout_s: float = 30.0, step_s: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < deadline:
        time.sleep(step_s)
    return bool(cond())


def _events(node) -> list[str]:
    return [state for _, state, _ in node.stats.failsafe_events if state != "lockstep"]


def _flying(h: OneNodeHarness, periods: int = 3) -> None:
    h.run(60.0, until=lambda: h.node.stats.periods >= periods and h.emu.emulator.mode == "OFFBOARD")
    assert h.node.stats.periods >= periods and h.emu.emulator.mode == "OFFBOARD" and not h.node.stats.failsafe_events


def test_gcs_takes_over_with_set_mode_and_the_node_never_fights_it(caplog):
    caplog.set_level(logging.INFO, logger="pps_bridge")
    h = OneNodeHarness()
    gcs = None
    try:
        _flying(h)
        emu = h.emu.emulator
        gcs = _gcs(h.emu)
        sent_at = emu.now_s()
        gcs.mav.set_mode_send(3, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode_of("px4", "POSCTL"))
        h.run(60.0, until=lambda: h.node.safety_state == SAFE_PILOT)
        assert h.node.safety_state == SAFE_PILOT
        assert emu.now_s() - sent_at < 3.0  # seen within the heartbeat that announced the change
        _, state, reason = h.node.stats.failsafe_events[-1]
        assert state == SAFE_PILOT and "OFFBOARD" in reason and "POSCTL" in reason
        # the pilot flies: no setpoint, no mode change from the node, while the mission goes on
        setpoints, requests, periods = h.node.driver.setpoints_sent, h.node.stats.mode_requests, h.node.stats.periods
        h.run(60.0, until=lambda: h.node.stats.periods >= periods + 4)
        assert h.node.stats.periods >= periods + 4  # the network part still decides every period
        assert emu.mode == "POSCTL" and h.node.driver.setpoints_sent == setpoints
        assert h.node.stats.mode_requests == requests
        h.stop.set()
        h.thread.join(timeout=5)
        h.node.shutdown()  # at exit too: the vehicle stays with the pilot, flying
        assert emu.mode == "POSCTL" and not emu.landed
        events = [r for r in caplog.records if r.getMessage() in ("supervisor_pilot", "shutdown_left_to_pilot")]
        assert [r.getMessage() for r in events] == ["supervisor_pilot", "shutdown_left_to_pilot"]
        assert events[0].levelno == logging.WARNING and events[0].fields["mode"] == "POSCTL"
    finally:
        if gcs is not None:
            gcs.close()
        h.close()


def test_telemetry_switched_off_holds_then_lands(caplog):
    caplog.set_level(logging.INFO, logger="pps_bridge")
    h = OneNodeHarness(telemetry_timeout_s=0.5, land_after_s=2.0)
    gcs = None
    try:
        _flying(h)
        emu = h.emu.emulator
        gcs = _gcs(h.emu)
        off_at = emu.now_s()
        gcs.mav.command_long_send(3, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                                  -1, 0, 0, 0, 0, 0)
        h.run(60.0, until=lambda: emu.mode == "LOITER")
        hold_at = emu.now_s()
        h.run(60.0, until=lambda: emu.mode == "LAND")
        land_at = emu.now_s()
        assert _events(h.node)[:2] == [SAFE_HOLD, SAFE_LAND], h.node.stats.failsafe_events
        reason = h.node.stats.failsafe_events[0][2]
        assert reason == "telemetry stale"  # heartbeats still came: not a lost vehicle
        assert hold_at - off_at < 0.5 + 3.0 and land_at - hold_at >= 2.0 - 0.1
        assert _wait(lambda: emu.landed, 30.0)
        held = [r for r in caplog.records if r.getMessage() == "supervisor_hold"]
        assert held and held[0].fields["reason"] == "telemetry stale"
    finally:
        if gcs is not None:
            gcs.close()
        h.close()


def test_vehicle_killed_node_holds_lands_gives_up_and_keeps_deciding():
    h = OneNodeHarness(heartbeat_timeout_s=1.5, land_after_s=1.0)
    try:
        _flying(h)
        h.node.supervisor.vehicle_lost_s = 3.5
        h.emu.stop()  # the autopilot process is gone: nothing answers on the link
        start = h.medium.period
        h.run(60.0, until=lambda: h.node.finished)
        assert h.node.finished and "failsafe landing done" in h.node.exit_reason
        assert _events(h.node)[:2] == [SAFE_HOLD, SAFE_LAND]
        assert "heartbeat lost" in h.node.stats.failsafe_events[0][2] and h.node.supervisor.vehicle_lost
        # mode requests never blocked the loop: it decided the periods the medium opened meanwhile
        assert h.medium.period - start >= 8 and h.node.decided_period >= h.medium.period - 2
    finally:
        h.close()


def test_medium_stalling_on_and_off_escalates_to_a_landing_then_the_node_is_done():
    h = OneNodeHarness(solution_timeout_s=1.0, land_after_s=4.0)
    try:
        _flying(h)
        emu = h.emu.emulator
        h.stepping.clear()  # stopped (SIGSTOP): no measurement, the solution goes stale
        h.run(60.0, until=lambda: h.node.safety_state == SAFE_HOLD)
        first_hold = emu.now_s()
        h.stepping.set()  # it runs again for a moment: back to offboard
        h.run(60.0, until=lambda: h.node.safety_state == SAFE_OK)
        h.stepping.clear()  # and stops for good (killed)
        h.run(60.0, until=lambda: emu.mode == "LAND")
        landed_from = emu.now_s()
        assert _events(h.node)[:4] == [SAFE_HOLD, SAFE_OK, SAFE_HOLD, SAFE_LAND], h.node.stats.failsafe_events
        # the land timer kept its first start: 4 s after the first hold, not 4 s after the second
        assert 4.0 - 0.1 <= landed_from - first_hold < 4.0 + 6.0
        assert _wait(lambda: emu.landed and h.node.finished, 30.0)
    finally:
        h.close()


def test_medium_drops_a_dead_node_after_one_timeout_and_takes_it_back():
    medium = RadioMedium(MediumConfig("s5", periods=12, speed=50.0, settings_timeout_s=1.0,
                                      env_options={"message_size": 64}))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.05)
    dead = {"from": 3, "until": 7}  # node 5 (R4) is silent in periods 3..6
    done = threading.Event()

    def nodes() -> None:  # eight stand-in nodes on one socket: settings for each period they are told of
        start = medium.scenario.initial_positions_m()
        hops = np.full(medium.world.num_sessions, medium.n).tolist()
        for i in range(medium.n):
            sock.sendto(wire.encode({"t": "pos", "node": i, "p": start[i], "v": [0, 0, 0]}), medium.address)
        while not done.is_set():
            try:
                data, _ = sock.recvfrom(wire.MAX_DATAGRAM)
            except TimeoutError:
                continue
            msg = wire.decode(data)
            if not msg or msg.get("t") != "meas":
                continue
            k = msg["period"]
            for i in range(medium.n):
                if i == 5 and dead["from"] <= k < dead["until"]:
                    continue
                sock.sendto(wire.encode({"t": "set", "node": i, "period": k, "tx_power_dbm": [10.0], "next_hop": hops,
                                         "set_rate": [0] * len(hops), "source_rate_bps": [0.0] * len(hops)}),
                            medium.address)

    thread = threading.Thread(target=nodes, daemon=True)
    thread.start()
    try:
        history = medium.serve()
    finally:
        done.set()
        thread.join(timeout=5)
        sock.close()
        medium.close()
    assert len(history) == 12 and medium.agents[5] == "R4"
    dropped = [rec["dropped_nodes"] for rec in history]
    assert dropped[:3] == [[]] * 3 and dropped[3] == ["R4"]  # missed period 3's deadline: dropped
    assert all(d == ["R4"] for d in dropped[3:7])  # 4..6 closed without waiting for it
    assert all(d == [] for d in dropped[8:])  # its settings for a current period again: back
    assert [rec["late_nodes"] for rec in history[:3]] == [[]] * 3


def test_companion_restarted_in_flight_takes_the_vehicle_over_without_takeoff():
    medium = RadioMedium(MediumConfig("s5", env_options={"message_size": 64}))
    port = free_base_port(span=1)
    base = free_base_port(span=120)
    opts = dict(scenario="s5", agent=2, controller="best_response", connection=f"udpin:127.0.0.1:{port}",
                swarm_key=KEY, peer_base_port=base, medium=medium.address, require_peers=False)
    first, start_m = build_node(NodeOptions(**opts))
    emu = EmulatorThread(EmulatorConfig(index=2, personality="px4", speed=4.0), port).start()
    second = None
    try:
        fly_to_start(first, start_m)
        assert emu.emulator.mode == "OFFBOARD" and not first.takeover
        first.close()  # the companion dies in flight (no landing); PX4 falls back to Hold
        assert _wait(lambda: emu.emulator.mode == "LOITER", 10.0)
        second, _ = build_node(NodeOptions(**opts))
        fly_to_start(second, start_m)
        takeoffs = [c for c, _ in emu.emulator.commands_seen if c == M.MAV_CMD_NAV_TAKEOFF]
        assert second.takeover and len(takeoffs) == 1  # only the first companion's
        assert emu.emulator.mode == "OFFBOARD" and not emu.emulator.landed
        np.testing.assert_allclose(emu.emulator.position_m[2], start_m[2], atol=0.3)
    finally:
        if second is not None:
            second.close()
        emu.stop()
        medium.close()


def test_sigterm_to_a_node_process_lands_and_writes_its_status(tmp_path):
    medium = RadioMedium(MediumConfig("s5", join_timeout_s=60.0, env_options={"message_size": 64}))
    port, base = free_base_port(span=1), free_base_port(span=120)
    status = tmp_path / "node2.json"
    log_path = tmp_path / "node2.log"
    cmd = [sys.executable, "-m", "pps_bridge", "node", "--scenario", "s5", "--agent", "2", "--controller",
           "best_response", "--connection", f"udpin:127.0.0.1:{port}", "--peer-base-port", str(base),
           "--medium", f"127.0.0.1:{medium.address[1]}", "--time-scale", "4", "--status-file", str(status),
           "--log-file", str(log_path)]
    proc = subprocess.Popen(cmd, cwd=REPO, env={**os.environ, KEY_ENV: KEY.hex()}, stderr=subprocess.PIPE)
    emu = EmulatorThread(EmulatorConfig(index=2, personality="px4", speed=4.0), port).start()
    try:
        positions = medium.scenario.initial_positions_m()
        for i in range(medium.n):
            if i != 2:
                medium.flight.report(i, positions[i], np.zeros(3))
                medium.reported[i] = True
        medium.wait_for_nodes()
        medium.start()

        def running_periods() -> int:
            try:
                data = json.loads(status.read_text())
            except (OSError, ValueError):
                return -1
            return data["periods"] if data.get("running") else -1

        deadline = time.monotonic() + 60.0
        while running_periods() < 3 and time.monotonic() < deadline:  # the status is written while it runs
            medium._receive(0.05)
            medium.step()
        assert running_periods() >= 3 and emu.emulator.mode == "OFFBOARD"
        term_at = emu.emulator.now_s()
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=20)
        assert rc == 0, proc.stderr.read().decode()
        assert emu.emulator.mode == "LAND" and emu.emulator.now_s() - term_at < 10.0
        final = json.loads(status.read_text())
        assert final["running"] is False and final["signal"] == "SIGTERM" and final["exit_reason"] == "signal SIGTERM"
        assert final["final_mode"] == "LAND"
        text = log_path.read_text()
        assert "event=node_stopping" in text and 'reason="signal SIGTERM"' in text
        assert "event=shutdown" in text and "want=LAND mode=LAND" in text
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
        emu.stop()
        medium.close()


@pytest.mark.slow
def test_a_node_killed_in_a_swarm_is_dropped_and_the_rest_fly_on(tmp_path):
    """17 processes: node R2 (index 3) is SIGKILLed at period 5; the medium drops it after one
    timeout, every other node flies all 40 periods and lands; R2's vehicle falls back to its
    autopilot's Hold (PX4 offboard loss), then its datalink-loss failsafe (the launcher's
    ``--datalink-loss land``, here COM_DL_LOSS_T = 5 s) lands it: no companion is needed for that."""
    launch = SwarmLaunch("s5", "best_response", 40, personality="px4", workdir=str(tmp_path), timeout_s=400.0,
                         extra_emulator_args={3: ["--datalink-loss-timeout", "5"]})
    killed = {}

    def on_period(rec) -> None:
        if rec["period"] == 4 and not killed:
            pid = _child_pid(tmp_path / "demo.log", "node3")
            os.kill(pid, signal.SIGKILL)
            killed["at"] = rec["period"]

    result = run_swarm(launch, on_period=on_period)
    assert killed and len(result["periods"]) == 40
    dropped = [rec["dropped_nodes"] for rec in result["periods"]]
    assert ["R2"] in dropped and dropped[-1] == ["R2"]
    for i, status in result["nodes"].items():
        if int(i) != 3:
            assert status["periods"] >= 40 and status["final_mode"] == "LAND", (i, status["failsafe_events"])
    vehicle = (tmp_path / "vehicle3.log").read_text()
    assert "event=datalink_lost" in vehicle and "action=land" in vehicle
    assert "event=vehicle_down" in vehicle and "landed=True" in vehicle


@pytest.mark.slow
def test_sigterm_to_the_demo_stops_every_child_and_the_nodes_land(tmp_path):
    out = tmp_path / "demo"
    proc = subprocess.Popen([sys.executable, "-m", "pps_bridge", "demo", "--scenario", "toy", "--controller",
                             "best_response", "--periods", "1000", "--speed", "4", "--out", str(out)], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert _wait(lambda: _medium_periods(out / "medium.json") >= 3, 300.0, 0.2)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 128 + signal.SIGTERM
        assert "stopped by SIGTERM" in proc.stderr.read().decode()
        pids = [int(line.split("pid=")[1].split()[0]) for line in (out / "demo.log").read_text().splitlines()
                if "event=child_started" in line]
        assert len(pids) == 11
        for pid in pids:
            with pytest.raises(ProcessLookupError):
                os.kill(pid, 0)
        for i in range(5):
            status = json.loads((out / f"node{i}.json").read_text())
            assert status["running"] is False and status["signal"] == "SIGTERM"
            assert status["final_mode"] == "LAND"
            assert (out / f"node{i}.log").stat().st_size > 0 and (out / f"vehicle{i}.log").exists()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


def _medium_periods(path) -> int:
    try:
        return len(json.loads(path.read_text())["periods"])
    except (OSError, ValueError, KeyError):
        return 0


def _child_pid(demo_log, name: str) -> int:
    for line in demo_log.read_text().splitlines():
        if "event=child_started" in line and f"child={name} " in line:
            return int(line.split("pid=")[1].split()[0])
    raise AssertionError(f"{name} not in {demo_log}")
