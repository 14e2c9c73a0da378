"""The radio-medium emulator: the shared air of a swarm whose radios are simulated.

Each node's simulated radio backend reports to it, over UDP, the vehicle's position (from its
telemetry) and the node's radio/network settings each control period (tx power, next hops,
controller-set source rates). The medium runs `swarm_env`'s one implementation of the radio model
and the fluid data plane — a `swarm_env.environment.world.SwarmWorld` whose flight backend is
replaced by `ReportedFlight` (the positions the vehicles reported) — and answers every node with
what its radio and network stack would measure: its `L1_physical`, `L3_network` and `L4_transport`
view (gains and SINR per neighbor, noise, interference, neighbor table, queues, throughput), cut
by `swarm_env.environment.observations.build_views` exactly as in the environment.

Pacing: period k closes when every node's settings for k have arrived and, from every node whose
settings say it samples rounds (``"samples": true``), its position at the end of period k (a
``pos`` report tagged with the period: the vehicle's position one control period of flight time
after it applied its decision) — or after ``settings_timeout_s``: the missing nodes keep their
last settings and positions, and are *dropped*: later periods no longer wait for them (a dead node
costs one timeout, not one per period) until they send the settings of a current period again —
and (``paced``) at least ``control_period_s / speed`` of wall time has elapsed since it opened.
The world steps at the sampled positions, so the measurements of period k + 1 are those of the
positions each node itself observes at the end of period k. Untagged position reports (the stream
before the mission) count only for nodes that do not sample rounds. After the last period no
measurement goes out, only "end" (no node decides or flies a period that never closes). The
per-period network throughput is written atomically to ``results_path`` as JSON.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pps_bridge import wire
from pps_bridge.errors import bridge_error
from pps_bridge.oplog import log_event
from swarm_env.environment.actions import MOTION_HOVER, check_value, gather_commands, stacked_box_bounds
from swarm_env.environment.config import EnvConfig
from swarm_env.environment.observations import build_views
from swarm_env.environment.spaces import POSITION_MARGIN_M, Layout, action_space
from swarm_env.environment.world import SwarmWorld
from swarm_env.files import atomic_path
from swarm_env.flight.base import FlightSetpoints, FlightState, make_state
from swarm_env.scenario import Scenario
from swarm_env.scenarios import get as get_scenario

RADIO_KEYS = ("L1_physical", "L3_network", "L4_transport")
log = logging.getLogger("pps_bridge.medium")


class ReportedFlight:
    """A flight "backend" that flies nothing: its state is what the vehicles last reported."""

    def __init__(self, num_nodes: int) -> None:
        self.positions_m = np.zeros((num_nodes, 3))
        self.velocities_mps = np.zeros((num_nodes, 3))
        self.time_s = 0.0

    def report(self, index: int, position_m: Any, velocity_mps: Any) -> bool:
        """Take a report; False (and nothing changes) unless both are 3 finite numbers."""
        try:
            p, v = np.asarray(position_m, dtype=float), np.asarray(velocity_mps, dtype=float)
        except (TypeError, ValueError):
            return False
        if p.shape == (3,) and v.shape == (3,) and np.isfinite(p).all() and np.isfinite(v).all():
            self.positions_m[index], self.velocities_mps[index] = p, v
            return True
        return False

    def reset(self, initial_positions_m: np.ndarray, rng: np.random.Generator) -> FlightState:
        return self.state()

    def apply(self, setpoints: FlightSetpoints) -> None:
        return None

    def advance(self, dt_s: float) -> FlightState:
        self.time_s += dt_s
        return self.state()

    def state(self) -> FlightState:
        n = len(self.positions_m)
        return make_state(self.positions_m, self.velocities_mps, np.zeros((n, 3)), self.time_s)

    def close(self) -> None:
        return None


@dataclass
class MediumConfig:
    scenario: str | Scenario = "s5"
    seed: int = 0
    periods: int = 30
    speed: float = 1.0
    bind: tuple[str, int] = ("127.0.0.1", 0)
    join_timeout_s: float = 120.0
    settings_timeout_s: float = 5.0
    results_path: str | None = None
    env_options: dict[str, Any] | None = None
    paced: bool = True  # False: a period closes as soon as every node reported (lockstep swarms)


class RadioMedium:
    """See the module docstring. ``serve()`` runs a whole mission; the pieces are public for tests."""

    def __init__(self, config: MediumConfig) -> None:
        self.config = config
        if not (math.isfinite(config.speed) and config.speed > 0):
            raise bridge_error("speed", config.speed, "a number > 0")
        self.scenario = get_scenario(config.scenario)
        options = {"physics": "kinematic", **(config.env_options or {})}
        self.env_config = EnvConfig.from_options(**options)
        self.layout = Layout.of(self.scenario, self.env_config)
        self.agents = list(self.scenario.node_ids)
        self.n = len(self.agents)
        self.world = SwarmWorld(self.scenario, self.env_config)
        self.world.flight.close()
        self.flight = ReportedFlight(self.n)
        self.world.flight = self.flight
        self.action_spaces = {a: action_space(self.scenario, self.env_config, i) for i, a in enumerate(self.agents)}
        self.bounds = stacked_box_bounds(self.action_spaces, self.agents)
        self.obs_lo = np.minimum(np.asarray(self.scenario.bounds.min_m) - POSITION_MARGIN_M, 0.0)
        self.obs_hi = np.asarray(self.scenario.bounds.max_m) + POSITION_MARGIN_M
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind(config.bind)
        self.addresses: dict[int, tuple[str, int]] = {}
        self.reported = np.zeros(self.n, dtype=bool)
        self.settings: dict[int, dict[str, Any]] = {}
        self.settings_period = np.full(self.n, -1)
        # round sampling: a node whose settings say ``samples`` reports its position at the end of
        # each period (tagged with the period); the period closes on those samples
        self.samples_rounds = np.zeros(self.n, dtype=bool)
        self.sample_period = np.full(self.n, -1)
        self.period = -1
        self.dropped = np.zeros(self.n, dtype=bool)  # missed a period's deadline: not waited for
        self.history: list[dict[str, Any]] = []
        self.bad_datagrams = 0
        self.created_wall_s = self.started_wall_s = time.monotonic()

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    # --- datagrams ------------------------------------------------------------------------------
    def _receive(self, timeout_s: float) -> None:
        self.sock.settimeout(max(timeout_s, 1e-4))
        try:
            data, addr = self.sock.recvfrom(wire.MAX_DATAGRAM)
        except (TimeoutError, BlockingIOError):
            return
        self.sock.setblocking(False)
        while True:
            self._handle(data, addr)
            try:
                data, addr = self.sock.recvfrom(wire.MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return

    def _handle(self, data: bytes, addr: tuple[str, int]) -> None:
        msg = wire.decode(data)
        node = msg.get("node") if msg else None
        if not isinstance(node, int) or not 0 <= node < self.n:
            self.bad_datagrams += 1
            return
        self.addresses[node] = addr
        kind = msg["t"]
        if kind == "pos":
            period = msg.get("period")
            if period is not None and not isinstance(period, int):
                self.bad_datagrams += 1
            elif period is None and self.sample_period[node] >= 0:
                return  # a round-sampling node's stream report: the period's sample stands
            elif period is not None and period < self.sample_period[node]:
                return  # an older period's sample arriving late
            elif self.flight.report(node, msg.get("p", ()), msg.get("v", ())):
                self.reported[node] = True
                if period is not None:
                    self.sample_period[node] = period
            else:
                self.bad_datagrams += 1
        elif kind == "set" and isinstance(msg.get("period"), int):
            self.settings[node] = msg
            self.settings_period[node] = max(self.settings_period[node], msg["period"])
            if self.dropped[node] and msg["period"] >= self.period:
                self.dropped[node] = False
                log_event(log, logging.INFO, "node_rejoined", node=self.agents[node], period=self.period)
            if msg.get("samples") is True:
                self.samples_rounds[node] = True

    def _send(self, node: int, message: dict[str, Any]) -> None:
        addr = self.addresses.get(node)
        if addr is not None:
            with contextlib.suppress(OSError):
                self.sock.sendto(wire.encode(message), addr)

    # --- the mission ------------------------------------------------------------------------------
    def wait_for_nodes(self) -> None:
        deadline = time.monotonic() + self.config.join_timeout_s
        while not self.reported.all():
            if time.monotonic() > deadline:
                missing = [self.agents[i] for i in np.flatnonzero(~self.reported)]
                raise TimeoutError(f"radio medium: nodes {missing} never reported a position")
            self._receive(0.05)

    def start(self) -> None:
        self.started_wall_s = time.monotonic()
        self.world.reset(self.config.seed)
        self.period = 0
        self._broadcast()

    def measurements(self) -> list[dict[str, Any]]:
        views = build_views(self.world.view_inputs(), self.layout, self.obs_lo, self.obs_hi)
        return [{k: views[i][k] for k in RADIO_KEYS} for i in range(self.n)]

    def _broadcast(self, kind: str = "meas") -> None:
        for i, view in enumerate(self.measurements()):
            self._send(i, {"t": kind, "period": self.period, "time_s": self.world.time_s, **view})

    def _action(self, i: int) -> dict[str, Any]:
        """A node's settings as an env action (motion is the vehicles' business, messages go peer to peer)."""
        w = self.world
        space = self.action_spaces[self.agents[i]]
        got = self.settings.get(i)
        keep_hop = np.where(w.next_hop[:, i] < 0, self.n, w.next_hop[:, i])
        return {
            "motion_mode": MOTION_HOVER,
            "velocity_mps": np.zeros(3, dtype=np.float32),
            "position_m": np.clip(w.positions_m[i], space["position_m"].low, space["position_m"].high),
            "tx_power_dbm": np.array(got["tx_power_dbm"] if got else [w.tx_power_dbm[i]], dtype=np.float32),
            "next_hop": np.array(got["next_hop"] if got else keep_hop, dtype=np.int64),
            "set_rate": np.array(got["set_rate"] if got else np.zeros(w.num_sessions), dtype=np.int8),
            "source_rate_bps": np.clip(np.array(got["source_rate_bps"] if got else w.source_rate_bps, dtype=float),
                                       space["source_rate_bps"].low, space["source_rate_bps"].high),
            "message": np.zeros(self.layout.message_size, dtype=np.float32),
        }

    def step(self, broadcast: bool = True) -> dict[str, Any]:
        """Close the current period with the settings received and the positions reported, then
        (``broadcast``) open the next one with its measurements."""
        actions = {}
        for i, agent in enumerate(self.agents):
            try:
                action = self._action(i)
                check_value(self.action_spaces[agent], action, agent, "clip")
            except (KeyError, TypeError, ValueError):  # settings out of the node's action space
                self.settings.pop(i, None)
                self.bad_datagrams += 1
                action = self._action(i)
            actions[agent] = action
        commands = gather_commands(actions, self.agents, self.action_spaces, self.world.sources, "clip", self.bounds)
        self.world.step(commands)
        snap = self.world.snapshot()
        record = {
            "period": self.period, "time_s": snap.time_s,
            "network_throughput_bps": float(np.sum(snap.session_throughput_bps)),
            "session_throughput_bps": snap.session_throughput_bps.tolist(),
            "objective_value": float(snap.objective_value),
            "positions_m": snap.positions_m.tolist(),
            "tx_power_dbm": self.world.tx_power_dbm.tolist(),
            "wall_s": time.monotonic() - self.started_wall_s,
            "late_nodes": [self.agents[i] for i in range(self.n) if not self._closed_by(i)],
            "dropped_nodes": [self.agents[i] for i in np.flatnonzero(self.dropped)],
        }
        self.history.append(record)
        self.period += 1
        if broadcast:
            self._broadcast()
        return record

    def _closed_by(self, i: int) -> bool:
        """Node i has sent what the current period needs: its settings and, if it samples rounds,
        its end-of-period position."""
        return bool(self.settings_period[i] >= self.period
                    and (not self.samples_rounds[i] or self.sample_period[i] >= self.period))

    def waiting(self) -> bool:
        return not all(self._closed_by(i) or self.dropped[i] for i in range(self.n))

    def drop_late(self) -> list[int]:
        """The nodes that missed the current period's deadline: dropped (the next periods do not wait)."""
        late = [i for i in range(self.n) if not self._closed_by(i) and not self.dropped[i]]
        for i in late:
            self.dropped[i] = True
            log_event(log, logging.WARNING, "node_dropped", node=self.agents[i], period=self.period,
                      after_s=self.config.settings_timeout_s)
        return late

    def serve(self, stop: Callable[[], bool] | None = None) -> list[dict[str, Any]]:
        """Wait for every node, run ``periods`` control periods, tell the nodes it is over, save results.
        ``stop()`` True (a signal) ends the mission early: the nodes are told, the results saved."""
        c = self.config
        self.wait_for_nodes()
        self.start()
        wall_period = self.scenario.control_period_s / c.speed
        for k in range(c.periods):
            if stop is not None and stop():
                break
            opened = time.monotonic()
            deadline = opened + c.settings_timeout_s
            while self.waiting() and time.monotonic() < deadline:
                self._receive(0.01)
            if self.waiting():
                self.drop_late()
            while c.paced and time.monotonic() < opened + wall_period:
                self._receive(max(0.0, opened + wall_period - time.monotonic()))
            self._receive(0.0)
            self.step(broadcast=k < c.periods - 1)  # after the last period no node decides again: the end
            if c.results_path:
                self.save(c.results_path)
        for _ in range(3):
            self._broadcast("end")
        log_event(log, logging.INFO, "mission_done", periods=len(self.history),
                  dropped=",".join(self.agents[i] for i in np.flatnonzero(self.dropped)) or None)
        if c.results_path:
            self.save(c.results_path, done=len(self.history) == c.periods)
        return self.history

    def save(self, path: str, done: bool = False) -> None:
        write_json_atomic(path, {"scenario": self.scenario.name, "seed": self.config.seed, "done": done,
                                 "bad_datagrams": self.bad_datagrams,
                                 "join_wall_s": self.started_wall_s - self.created_wall_s, "periods": self.history})

    def close(self) -> None:
        self.world.close()
        self.sock.close()


def write_json_atomic(path: str, data: Any) -> None:
    """Write JSON to a temporary file beside ``path`` (mode set by the umask, as ``open()`` gives), then
    rename it over ``path``: readers see the old file or the new one, never half of one."""
    with atomic_path(path, ".json") as tmp, open(tmp, "w") as f:
        json.dump(data, f)
