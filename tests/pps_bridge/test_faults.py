"""Fault tests on one real node (in-process threads): vehicle heartbeat loss → hold then land; a
stale solution → hold; forged and replayed peer packets reach the node and are dropped."""

from __future__ import annotations

import threading
import time

import numpy as np

from pps_bridge.emulator import EmulatorConfig, EmulatorThread
from pps_bridge.launch import NodeOptions, build_node, fly_to_start
from pps_bridge.medium import MediumConfig, RadioMedium
from pps_bridge.peer import PeerCodec
from pps_bridge.safety import SAFE_HOLD, SAFE_LAND, SAFE_OK, Watchdog
from pps_bridge.swarm import free_base_port

KEY = bytes(range(32))


class OneNodeHarness:
    """Node R1 (index 2) against an emulated PX4 and an in-process medium; the other seven nodes'
    positions are reported as fixed at their start positions."""

    def __init__(self, **options) -> None:
        self.medium = RadioMedium(MediumConfig("s5", join_timeout_s=30.0, env_options={"message_size": 64}))
        self.base = free_base_port(span=120)
        opts = NodeOptions(scenario="s5", agent=2, controller="best_response", connection="udpin:127.0.0.1:0",
                           swarm_key=KEY, peer_base_port=self.base, medium=self.medium.address,
                           require_peers=False, **options)
        self.node, self.start_m = build_node(opts)
        port = self.node.driver.link.local_address[1]
        self.emu = EmulatorThread(EmulatorConfig(index=2, personality="px4", speed=4.0), port).start()
        self.modes: list[str] = []
        self.error: Exception | None = None
        self.stop = threading.Event()
        self.stepping = threading.Event()
        self.stepping.set()
        self.thread = threading.Thread(target=self._node_loop, daemon=True)

    def _node_loop(self) -> None:
        try:
            fly_to_start(self.node, self.start_m, self.stop)
        except Exception as err:
            self.error = err
            return
        while not self.stop.is_set():
            self.node.poll_once(0.005)

    def run(self, wall_s: float, period_s: float = 0.25, until=None) -> None:
        """Step the medium every ``period_s`` for ``wall_s``, or only until ``until()`` holds (then the
        test waits for an event, however slowly a loaded machine gets there, instead of a fixed time)."""
        m = self.medium
        positions = m.scenario.initial_positions_m()
        for i in range(m.n):
            if i != 2:
                m.flight.report(i, positions[i], np.zeros(3))
                m.reported[i] = True
        if m.period < 0:
            self.thread.start()
            m.wait_for_nodes()
            m.start()
        end = time.monotonic() + wall_s
        next_step = time.monotonic() + period_s
        while time.monotonic() < end and not (until is not None and until()):
            m._receive(0.01)
            self.modes.append(self.emu.emulator.mode)
            if time.monotonic() >= next_step and self.stepping.is_set():
                m.step()
                next_step += period_s

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5)
        self.node.close()
        self.emu.stop()
        self.medium.close()


def _first(seq, item, start=0):
    return next(k for k in range(start, len(seq)) if seq[k] == item)


def test_watchdog_rules():
    w = Watchdog(heartbeat_timeout_s=1.0, peer_timeout_s=2.0, solution_timeout_s=1.0, land_after_s=5.0)
    assert w.check(0.0, 0.1, 0.1, 0.1) == SAFE_OK
    assert w.check(1.0, 1.5, 0.1, 0.1) == SAFE_HOLD and "heartbeat" in w.reason
    assert w.check(5.9, 1.5, 0.1, 0.1) == SAFE_HOLD
    assert w.check(6.0, 1.5, 3.0, 0.1) == SAFE_LAND and "peers" in w.reason
    assert w.check(7.0, 0.1, 0.1, 0.1) == SAFE_OK


def test_vehicle_heartbeat_loss_holds_then_lands():
    h = OneNodeHarness(heartbeat_timeout_s=2.2, land_after_s=1.5)  # heartbeats come at 1 Hz
    try:
        h.run(60.0, until=lambda: h.node.stats.periods >= 5 and h.emu.emulator.mode == "OFFBOARD")
        assert h.node.stats.periods >= 5 and h.emu.emulator.mode == "OFFBOARD"
        assert not h.node.stats.failsafe_events
        h.emu.emulator.heartbeat = lambda: None  # the autopilot's heartbeat stops; commands still work
        h.run(60.0, until=lambda: len(h.node.stats.failsafe_events) >= 2 and "LAND" in h.modes)
        events = [state for _, state, _ in h.node.stats.failsafe_events]
        assert events[:2] == [SAFE_HOLD, SAFE_LAND], h.node.stats.failsafe_events
        assert "heartbeat" in h.node.stats.failsafe_events[0][2]
        hold_at = _first(h.modes, "LOITER")
        land_at = _first(h.modes, "LAND", hold_at)
        assert hold_at < land_at
        deadline = time.monotonic() + 10
        while not h.emu.emulator.landed and time.monotonic() < deadline:
            time.sleep(0.05)
        assert h.emu.emulator.landed
    finally:
        h.close()


def test_stale_solution_holds_and_forged_or_replayed_peers_are_dropped():
    h = OneNodeHarness(solution_timeout_s=1.0, land_after_s=30.0)
    try:
        h.run(60.0, until=lambda: h.node.stats.periods >= 3 and h.emu.emulator.mode == "OFFBOARD")
        assert h.node.safety_state == SAFE_OK and not h.node.stats.failsafe_events
        # forged, replayed and malformed packets at the node's peer port
        good = PeerCodec(KEY, 0, 8)
        forger = PeerCodec(b"x" * 32, 0, 8)
        addr = ("127.0.0.1", h.base + 2)
        sock = h.node.peers.sock
        packet = good.encode(h.medium.period, np.zeros(64), to=2)
        for data in (packet, packet, forger.encode(h.medium.period, np.zeros(64), to=2), b"\x00" * 10):
            sock.sendto(data, addr)
        h.stepping.clear()  # the medium stops: no measurement, the solution goes stale
        h.run(60.0, until=lambda: h.node.peers.codec.counters.malformed >= 1 and h.emu.emulator.mode == "LOITER")
        c = h.node.peers.codec.counters
        assert (c.accepted, c.replayed, c.forged, c.malformed) == (1, 1, 1, 1)
        assert [s for _, s, _ in h.node.stats.failsafe_events][:1] == [SAFE_HOLD]
        assert "solution stale" in h.node.stats.failsafe_events[0][2]
        assert h.emu.emulator.mode == "LOITER"
        h.stepping.set()  # fresh solutions again: back to offboard control
        h.run(60.0, until=lambda: h.node.safety_state == SAFE_OK and h.emu.emulator.mode == "OFFBOARD")
        assert h.node.safety_state == SAFE_OK and h.emu.emulator.mode == "OFFBOARD"
        h.stop.set()
        h.thread.join(timeout=5)
        h.node.on_exit = "hold"  # a clean shutdown that hands control back to the autopilot
        h.node.shutdown()
        assert h.emu.emulator.mode == "LOITER" and not h.emu.emulator.landed
    finally:
        h.close()
