"""Attacks on the node's links, on loopback: junk and forged-id frames on its MAVLink port (the link is
pinned to its autopilot), MAVLink 2 signing (a wrong key or an unsigned sender is ignored), forged,
replayed and flooded peer packets (per-drone keys, boot epochs, cheap pre-checks and rate limits),
and the emulator's datalink-loss failsafe when the companion dies.

Outcomes are asserted on protocol events and the emulator's clock, with generous deadlines."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from test_faults import OneNodeHarness

from pps_bridge.emulator import EmulatorConfig, EmulatorThread
from pps_bridge.mavlink_link import udpin, udpout
from pps_bridge.safety import SAFE_OK

M = mavlink2


def _wait(cond, timeout_s: float = 30.0, step_s: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < deadline:
        time.sleep(step_s)
    return bool(cond())


def _frame(msg, system: int, component: int = 1) -> bytes:
    return msg.pack(M.MAVLink(None, srcSystem=system, srcComponent=component))


class _Sender(threading.Thread):
    """Sends ``datagrams`` in turn to ``address`` from its own socket, every ``every_s``, until stopped."""

    def __init__(self, address: tuple[str, int], datagrams: list[bytes], every_s: float = 0.005) -> None:
        super().__init__(daemon=True)
        import socket

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.address, self.datagrams, self.every_s = address, datagrams, every_s
        self.sent = 0
        self.halt = threading.Event()

    def run(self) -> None:
        while not self.halt.is_set():
            self.sock.sendto(self.datagrams[self.sent % len(self.datagrams)], self.address)
            self.sent += 1
            time.sleep(self.every_s)

    def stop(self) -> None:
        self.halt.set()
        self.join(timeout=5)
        self.sock.close()


def test_junk_and_forged_ids_on_the_mavlink_port_never_redirect_the_setpoints():
    h = OneNodeHarness()
    junk = None
    try:
        h.run(60.0, until=lambda: h.node.stats.periods >= 3 and h.emu.emulator.mode == "OFFBOARD")
        emu, link = h.emu.emulator, h.node.driver.link
        assert emu.mode == "OFFBOARD" and link.pins == 1
        pinned = link.pinned_address
        far = M.MAVLink_local_position_ned_message(0, 50.0, 50.0, -30.0, 0, 0, 0)
        hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, M.MAV_STATE_ACTIVE, 3)
        # 1-byte junk, the right ids from the wrong address, a forged system id, a forged position
        junk = _Sender(link.local_address, [b"\x00", _frame(hb, 3), _frame(hb, 7), _frame(far, 3)])
        setpoints, start_s, mark = emu.setpoints_received, emu.now_s(), len(h.modes)
        junk.start()
        h.run(120.0, until=lambda: junk.sent >= 400 and emu.now_s() - start_s >= 3.0)  # 3 x COM_OF_LOSS_T
        assert junk.sent >= 400 and emu.now_s() - start_s >= 3.0
        assert set(h.modes[mark:]) == {"OFFBOARD"}  # never fell to LOITER
        assert emu.setpoints_received - setpoints >= 10 * 2.0  # the 10 Hz stream kept reaching it
        assert link.pinned_address == pinned and link.pins == 1 and link.remote == pinned
        assert link.foreign_datagrams >= 0.9 * junk.sent  # dropped before parsing
        assert h.node.safety_state == SAFE_OK and not h.node.stats.failsafe_events
        tel = h.node.driver.telemetry
        assert tel is not None and float(np.linalg.norm(tel.position_m - h.start_m)) < 2.0  # not the forged one
    finally:
        if junk is not None:
            junk.stop()
        h.close()


def test_pinned_link_learns_a_restarted_autopilot_only_after_the_old_one_went_silent():
    link = udpin(("127.0.0.1", 0), source_system=3, source_component=191, pin=True, expect_system=3,
                 expect_component=1, repin_after_s=0.3)
    first = udpout(link.local_address, source_system=3, source_component=1)
    second = udpout(link.local_address, source_system=3, source_component=1)
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, M.MAV_STATE_ACTIVE, 3)
    def heard(sender) -> bool:  # a HEARTBEAT from ``sender`` came through the link
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            if link.recv(0.05):
                return link.pinned_address == sender.local_address
        return False

    try:
        first.send(hb)
        assert heard(first) and link.pins == 1
        second.send(hb)  # the first one is alive: refused, unparsed
        first.send(hb)
        assert heard(first) and link.foreign_datagrams == 1
        time.sleep(0.4)  # the first one is silent past repin_after_s: a valid HEARTBEAT may take over
        second.sock.sendto(b"\x00", link.local_address)  # (junk never does)
        second.send(hb)
        assert heard(second) and link.pins == 2 and link.remote == second.local_address
    finally:
        for x in (link, first, second):
            x.close()


# --- the emulator's datalink-loss failsafe ------------------------------------------------------------
def test_companion_killed_in_flight_the_vehicle_lands_after_com_dl_loss_t():
    """A node's companion dies without landing (as SIGKILL leaves it): PX4 leaves OFFBOARD for Hold after
    COM_OF_LOSS_T, then NAV_DLL_ACT = land after COM_DL_LOSS_T without a companion HEARTBEAT."""
    from test_faults import KEY

    from pps_bridge.launch import NodeOptions, build_node, fly_to_start
    from pps_bridge.medium import MediumConfig, RadioMedium
    from pps_bridge.swarm import free_base_port

    medium = RadioMedium(MediumConfig("s5", env_options={"message_size": 64}))
    port, base = free_base_port(span=1), free_base_port(span=120)
    node, start_m = build_node(NodeOptions(scenario="s5", agent=2, controller="best_response",
                                           connection=f"udpin:127.0.0.1:{port}", swarm_key=KEY, peer_base_port=base,
                                           medium=medium.address, require_peers=False))
    emu = EmulatorThread(EmulatorConfig(index=2, personality="px4", speed=4.0, datalink_loss_action="land",
                                        datalink_loss_timeout_s=5.0), port).start()
    e = emu.emulator
    try:
        fly_to_start(node, start_m)
        assert e.mode == "OFFBOARD" and not e.landed and e.link_heartbeat_s is not None
        node.close()  # the companion is gone: no landing, no heartbeat, no setpoint
        assert _wait(lambda: e.mode == "LAND", 60.0)
        land_at = e.now_s()
        last_heartbeat = e.link_heartbeat_s - e.boot_wall_s  # (vehicle clock = wall clock here)
        assert 5.0 <= land_at - last_heartbeat < 5.0 + 2.0
        assert e.datalink_failsafes == 1 and any("Data link lost: LAND" in t for _, t in e.statustexts)
        assert _wait(lambda: e.landed and not e.armed, 60.0)
        assert any("Offboard lost" in t for _, t in e.statustexts)  # COM_OF_LOSS_T came first (to Hold)
    finally:
        emu.stop()
        medium.close()


def test_ardupilot_gcs_failsafe_returns_home_and_lands_and_the_mode_stands_when_the_link_returns(bench_factory):
    b = bench_factory("ardupilot", rtl_altitude_m=3.0)
    b.takeoff(2.0)
    lat, lon, _ = b.emu.geo.to_global(np.array([2.0, -2.0, 0.0]))
    assert b.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, float("nan"), lat, lon, 2.0,
                     frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) == M.MAV_RESULT_ACCEPTED
    assert b.until(lambda: np.linalg.norm(b.emu.position_m - [2.0, -2.0, 2.0]) < 0.1, vehicle_s=30)
    for name, value in (("FS_GCS_TIMEOUT", 2.0), ("FS_GCS_ENABLE", 1.0)):  # GCS failsafe on: RTL after 2 s
        b.send(M.MAVLink_param_set_message(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))
    gcs_hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    b.send(gcs_hb)  # the GCS is heard once, then goes silent
    assert b.until(lambda: b.emu.link_heartbeat_s is not None and b.emu.params["FS_GCS_ENABLE"] == 1.0,
                   vehicle_s=1e9, wall_s=10)
    assert b.until(lambda: b.emu.mode == "RTL", vehicle_s=1e9, wall_s=30)
    silent_s = time.monotonic() - b.emu.link_heartbeat_s
    assert silent_s >= 2.0 and any("GCS Failsafe: RTL" in t for _, t in b.emu.statustexts)
    b.send(gcs_hb)  # the link is back: the vehicle stays in RTL (the failsafe's mode stands)
    assert b.until(lambda: b.emu.landed, vehicle_s=60)
    np.testing.assert_allclose(b.emu.position_m, [0.0, 0.0, 0.0], atol=0.35)  # home, on the ground
    assert b.emu.mode == "RTL" and not b.emu.datalink_lost and b.emu.datalink_failsafes == 1


# --- MAVLink 2 signing ----------------------------------------------------------------------------------
SIGNING_KEY = bytes(range(100, 132))


def test_signed_node_flies_and_a_wrong_key_or_unsigned_gcs_is_ignored():
    from test_faults import KEY

    from pps_bridge.launch import NodeOptions, build_node, fly_to_start
    from pps_bridge.medium import MediumConfig, RadioMedium
    from pps_bridge.modes import custom_mode_of
    from pps_bridge.swarm import free_base_port

    medium = RadioMedium(MediumConfig("s5", env_options={"message_size": 64}))
    port, base = free_base_port(span=1), free_base_port(span=120)
    node, start_m = build_node(NodeOptions(scenario="s5", agent=2, controller="best_response",
                                           connection=f"udpin:127.0.0.1:{port}", swarm_key=KEY, peer_base_port=base,
                                           medium=medium.address, require_peers=False, signing_key=SIGNING_KEY))
    emu = EmulatorThread(EmulatorConfig(index=2, personality="px4", speed=4.0), port, signing_key=SIGNING_KEY,
                         require_signing=True).start()
    e = emu.emulator
    vehicle = e.link.local_address
    wrong = udpout(vehicle, source_system=255, source_component=190, signing_key=bytes(32))
    unsigned = udpout(vehicle, source_system=254, source_component=190)
    try:
        fly_to_start(node, start_m)  # every frame both ways signed: takeoff, stream, OFFBOARD
        assert e.mode == "OFFBOARD" and not e.landed and node.driver.link.signing_rejected == 0
        setpoints, seen = e.setpoints_received, len(e.commands_seen)
        for gcs in (wrong, unsigned):
            posctl = custom_mode_of("px4", "POSCTL")
            gcs.send(M.MAVLink_set_mode_message(3, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, posctl))
            gcs.send(M.MAVLink_command_long_message(3, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0))
        assert _wait(lambda: e.link.signing_rejected >= 4, 10.0)
        assert _wait(lambda: e.setpoints_received >= setpoints + 10, 10.0)  # the signed stream still arrives
        assert e.mode == "OFFBOARD" and not e.landing and len(e.commands_seen) == seen  # nothing obeyed or acked
    finally:
        for x in (wrong, unsigned):
            x.close()
        node.close()
        emu.stop()
        medium.close()


def test_emulate_and_node_cli_take_a_signing_key_file(tmp_path, capsys, monkeypatch):
    from pps_bridge.cli import emulate_main, node_main
    from pps_bridge.frames import VehicleFrame
    from pps_bridge.motion_driver import CommandTimeoutError, MavlinkMotionDriver
    from pps_bridge.safety import SetpointGuard
    from pps_bridge.swarm import free_base_port

    key_file = tmp_path / "mavlink.key"
    key_file.write_text(SIGNING_KEY.hex() + "\n")
    base = free_base_port(span=2)
    guard = SetpointGuard(np.array([-5.0, -5.0, 0.0]), np.array([5.0, 5.0, 5.0]), 1.0)
    signed = MavlinkMotionDriver(udpin(("127.0.0.1", base), source_system=1, source_component=191,
                                       signing_key=SIGNING_KEY), VehicleFrame(), guard).start()
    code: list[int] = []
    t = threading.Thread(target=lambda: code.append(emulate_main(
        ["--base-port", str(base), "--signing-key", str(key_file), "--duration", "4"])))
    t.start()
    try:
        signed.connect(5.0)
        assert signed.command(M.MAV_CMD_REQUEST_MESSAGE, float(M.MAVLINK_MSG_ID_HOME_POSITION)) == 0  # ACCEPTED
        unsigned = udpout(signed.link.remote, source_system=2, source_component=191)
        driver = MavlinkMotionDriver(unsigned, VehicleFrame(), guard, ack_timeout_s=0.3, retries=1,
                                     target_system=1)
        with pytest.raises(CommandTimeoutError):  # the vehicle requires signing: no answer
            driver.command(M.MAV_CMD_REQUEST_MESSAGE, float(M.MAVLINK_MSG_ID_HOME_POSITION))
        unsigned.close()
    finally:
        t.join(timeout=15)
        signed.close()
    assert code == [0]
    assert "signing=required" in capsys.readouterr().err  # (the vehicle's log line says it)
    monkeypatch.setenv("SWARMCONTROL_SWARM_KEY", bytes(range(32)).hex())
    short = tmp_path / "short.key"
    short.write_bytes(b"0123456789")
    for argv, main in ((["--signing-key", str(tmp_path / "none")], emulate_main),
                       (["--signing-key", str(short)], emulate_main),
                       (["--agent", "R1", "--connection", "none", "--signing-key", str(short)], node_main)):
        assert main(argv) == 2
        line = capsys.readouterr().err.strip()
        assert "--signing-key" in line and "allowed:" in line and "\n" not in line, line


# --- peer packets: per-drone keys, boot epochs, pre-checks, rate limits --------------------------------
PEER_SWARM_KEY = bytes(range(200, 232))


def test_a_drone_holding_its_own_keys_cannot_pose_as_another():
    from pps_bridge.peer import PeerCodec, PeerKeys, derive_peer_keys

    keys = [derive_peer_keys(PEER_SWARM_KEY, i, 4) for i in range(4)]
    assert PeerKeys.from_json(keys[0].to_json()) == keys[0]
    a, b, c = (PeerCodec(keys[i], i, 4) for i in range(3))
    assert c.decode(a.encode(1, np.ones(3), to=2)).sender == 0 and c.decode(b.encode(1, np.ones(3), to=2)).sender == 1
    # drone 0 (A) forges a packet from drone 1 (B) to drone 2 (C) with every key it holds: none is B's
    a.node_index = 1
    body = a.body(2, np.ones(3))
    for key in [keys[0].receive_root, *keys[0].send.values()]:
        import hashlib
        import hmac

        forged = body + hmac.new(key, body, hashlib.sha256).digest()
        assert c.decode(forged) is None
    assert c.counters.forged == 1 + len(keys[0].send) and c.counters.accepted == 2
    # a packet A sealed for C is no good at D either (each pair has its own key)
    d = PeerCodec(keys[3], 3, 4)
    a.node_index = 0
    assert d.decode(a.encode(3, np.ones(3), to=2)) is None and d.counters.forged == 1


def test_a_restarted_sender_rejoins_and_one_huge_sequence_number_locks_nobody_out():
    from pps_bridge.peer import PeerCodec, derive_peer_keys

    rx = PeerCodec(derive_peer_keys(PEER_SWARM_KEY, 1, 2), 1, 2)
    before = PeerCodec(derive_peer_keys(PEER_SWARM_KEY, 0, 2), 0, 2, epoch=1_000)
    old = [before.encode(k, np.ones(2), to=1) for k in range(5)]
    assert all(rx.decode(p) is not None for p in old)
    before._seq = 10**7 - 1  # one valid packet with sequence 10^7 (a bug, or a key holder's doing)
    assert rx.decode(before.encode(5, np.ones(2), to=1)) is None and rx.counters.implausible == 1
    before._seq = 5
    assert rx.decode(before.encode(6, np.ones(2), to=1)) is not None  # the sender's next packet still counts
    after = PeerCodec(derive_peer_keys(PEER_SWARM_KEY, 0, 2), 0, 2, epoch=2_000)  # restarted: seq from 1 again
    assert rx.decode(after.encode(7, np.ones(2), to=1)) is not None and rx.counters.restarts == 1
    assert rx.decode(after.encode(8, np.ones(2), to=1)).seq == 2
    assert rx.decode(old[0]) is None and rx.decode(before.encode(9, np.ones(2), to=1)) is None  # the old boot
    assert rx.counters.replayed == 2 and rx.counters.accepted == 8


def test_cheap_checks_come_before_the_hmac_and_one_source_is_rate_limited(monkeypatch):
    import hmac as hmac_module

    from pps_bridge import peer
    from pps_bridge.peer import RATE_BURST, PeerCodec, derive_peer_keys

    rx = PeerCodec(derive_peer_keys(PEER_SWARM_KEY, 1, 3), 1, 3)
    rx.rate.clock = lambda: 0.0  # the bucket refills with time: frozen, the count cannot depend on machine speed
    tx = PeerCodec(derive_peer_keys(PEER_SWARM_KEY, 0, 3), 0, 3)
    good = tx.encode(1, np.ones(4), to=1)
    calls = [0]
    real = hmac_module.new

    def counting(*args, **kwargs):
        calls[0] += 1
        return real(*args, **kwargs)

    monkeypatch.setattr(peer.hmac, "new", counting)
    cheap = [b"", b"\x00", good[:40], b"XXXX" + good[4:], good[:4] + b"\x09" + good[5:], good + b"\x00" * 4,
             good[:5] + (7).to_bytes(2, "big") + good[7:], good[:5] + (1).to_bytes(2, "big") + good[7:]]
    for junk in cheap:
        assert rx.decode(junk, ("10.0.0.9", 1)) is None
    assert calls[0] == 0 and rx.counters.malformed == 6 and rx.counters.unknown == 2
    forged = good[:-1] + bytes([good[-1] ^ 1])
    flood = [rx.decode(forged, ("10.0.0.9", 1)) for _ in range(int(RATE_BURST) + 100)]
    # the junk above never reached the bucket: exactly its burst is checked, the rest refused unread
    assert not any(flood) and rx.counters.forged == RATE_BURST and rx.counters.rate_limited == 100
    assert calls[0] <= RATE_BURST + 10
    assert rx.decode(good, ("127.0.0.1", 5)) is not None  # another source (the real peer) is still heard


def test_a_forged_peer_flood_never_stops_the_node_deciding_each_period():
    """A keyless flood of well-formed forged packets (another process, as fast as it can) at the node's
    peer port: the node decides every period the medium opens during it."""
    import subprocess
    import sys

    flooder = """
import socket, struct, sys, time
port = int(sys.argv[1])
socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(4)]
header = struct.Struct("!4sBHQQdiH")
k = 0
while True:
    k += 1
    body = header.pack(b"SCPM", 2, k % 8 if k % 8 != 2 else 0, 1, k, time.time(), 0, 64) + bytes(256)
    socks[k % 4].sendto(body + bytes(32), ("127.0.0.1", port))
"""
    h = OneNodeHarness()
    proc = None
    try:
        h.run(60.0, until=lambda: h.node.stats.periods >= 3 and h.emu.emulator.mode == "OFFBOARD")
        c = h.node.peers.codec.counters
        proc = subprocess.Popen([sys.executable, "-c", flooder, str(h.base + 2)])
        assert _wait(lambda: c.forged + c.rate_limited >= 2000, 30.0)  # the flood reaches the node
        # paced by events, not wall time: open a period, then wait until the node has decided it while
        # at least 200 more forged packets arrived, then open the next
        flooded = lambda: c.forged + c.rate_limited  # noqa: E731
        first = h.medium.period + 1
        for _ in range(9):
            h.medium.step()
            period, before = h.medium.period, flooded()
            h.run(60.0, period_s=1e9, until=lambda p=period, b=before: flooded() >= b + 200
                  and any(r["period"] >= p for r in list(h.node.stats.rounds)))
        last = h.medium.period
        assert flooded() >= 2000 + 9 * 200 and proc.poll() is None  # flooded throughout
        decided = {r["period"] for r in list(h.node.stats.rounds)}
        assert set(range(first, last + 1)) <= decided  # every period of the flood decided
        assert h.node.safety_state == SAFE_OK and h.emu.emulator.mode == "OFFBOARD"
        assert c.rate_limited > 0 and c.accepted == 0
    finally:
        if proc is not None:
            proc.kill()
            proc.wait(timeout=5)
        h.close()


def test_keys_command_writes_one_private_file_per_drone_and_the_node_reads_it(tmp_path, capsys, monkeypatch):
    import os
    import stat

    from pps_bridge.cli import keys_main, node_main
    from pps_bridge.peer import PeerKeys, derive_peer_keys

    monkeypatch.setenv("SWARMCONTROL_SWARM_KEY", PEER_SWARM_KEY.hex())
    assert keys_main(["--nodes", "3", "--out", str(tmp_path / "k")]) == 0
    for i in range(3):
        path = tmp_path / "k" / f"node{i}.keys"
        assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
        assert PeerKeys.from_json(path.read_text()) == derive_peer_keys(PEER_SWARM_KEY, i, 3)
    capsys.readouterr()
    bad = tmp_path / "bad.keys"
    bad.write_text('{"node": 0}')
    monkeypatch.delenv("SWARMCONTROL_SWARM_KEY")
    for path in (bad, tmp_path / "missing.keys"):
        assert node_main(["--agent", "R1", "--connection", "none", "--peer-key-file", str(path)]) == 2
        line = capsys.readouterr().err.strip()
        assert "--peer-key-file" in line and "allowed:" in line and "\n" not in line, line
    assert keys_main(["--nodes", "0", "--out", str(tmp_path)]) == 2
