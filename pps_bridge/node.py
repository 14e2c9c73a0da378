"""One drone's Programmable Protocol Stack: register plane, decision plane and data plane together.

Per control period (the radio medium's measurement for period k opens it):

1. the radio measurement goes to LUT_L1/L3/L4, the peers' messages to the inbox (delivered by the
   environment's rule), the vehicle's telemetry is already in LUT_L0 (the motion driver's thread);
2. the decision plane builds the observation (the environment's exact form), runs the policy and
   writes LUT_S0…S4;
3. the data plane applies them: motion setpoint to the vehicle (through the geofence and speed
   guard), tx power to the radio, next hops and source rates to the network/transport layer, the
   message to the peers.

Safety: the on-board separation filter (`SeparationFilter`, the simulation's barrier with the
neighbors' position beacons) streams the filtered velocity while the barrier binds (without it,
position targets keep the scenario's separation from the neighbors the node hears,
`keep_separation`); `LatencyCompensation` moves position targets to make up for the decision's
latency; then the driver's guard applies the geofence and speed limit; a `Watchdog`
turns a lost vehicle heartbeat, lost peers or a stale solution into hold (the autopilot's hold
mode) and, after ``land_after_s``, a landing. On exit the node lands or
hands control back to the autopilot's hold mode (``on_exit``).

Lockstep (``lockstep=True``, against emulators started with ``--lockstep``): after each decision the
node flies the period itself, one physics step of the simulation at a time (`MavlinkMotionDriver.
lockstep_step`), and samples the vehicle exactly at the period's end; free nodes exchange a position
beacon per step (tagged with the step) and filter their command with the neighbors' positions of
that same step, as the simulation's barrier does every physics step. Each decision waits for every
expected peer message (up to ``lockstep_wait_s``). The bridge then flies the simulation's trajectory
(up to float32 telemetry), so a bridge run can be compared with the pure simulation period by period.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pps_bridge.decision import SOLUTION_LAYOUT, DecisionPlane
from pps_bridge.errors import BridgeError, bridge_error
from pps_bridge.modes import HOLD_MODE, LAND_MODE
from pps_bridge.motion_driver import MavlinkMotionDriver
from pps_bridge.observation import PeerInbox, build_observation
from pps_bridge.peer import PeerEndpoint
from pps_bridge.radio import RadioMeasurement, SimulatedRadio
from pps_bridge.register import RegisterPlane
from pps_bridge.safety import (
    SAFE_HOLD,
    SAFE_LAND,
    SAFE_OK,
    LatencyCompensation,
    SeparationFilter,
    Watchdog,
    keep_separation,
)
from swarm_env.environment.actions import MOTION_HOVER, MOTION_POSITION, MOTION_VELOCITY

ON_EXIT = ("land", "hold")
MAX_EXTRAPOLATION_S = 0.1  # wall seconds a telemetry report is moved on by its velocity at most
ROUND_LOG = 1000  # the last rounds' records kept in the status
DEFAULT_PEER_DEADLINE = 0.25  # the decision waits at most this fraction of the control period for peer messages
BEACON_HZ = 50.0  # position beacons to the neighbors near enough for the separation filter (wall Hz, at most)
MAX_BEACON_EXTRAPOLATION_S = 0.25  # wall seconds a neighbor's beacon is moved on by its velocity at most
LOCKSTEP_STEPS_KEPT = 64  # lockstep beacons kept per neighbor (one not waiting for us runs < a period ahead)
ACTIVATION_MARGIN_M = 0.25  # the filter takes over within the barrier's reach + this (estimates are not exact)


@dataclass
class NodeStats:
    periods: int = 0
    decision_failures: int = 0
    failsafe_events: list[tuple[float, str, str]] = field(default_factory=list)
    act_time_s: list[float] = field(default_factory=list)
    telemetry_age_at_setpoint_s: list[float] = field(default_factory=list)
    rounds: list[dict[str, Any]] = field(default_factory=list)  # per period: what the decision used
    late_messages: int = 0  # peer messages that arrived after the round they were meant for was decided
    deadline_misses: int = 0  # rounds decided at the deadline without every expected neighbor's message
    peer_wait_s: list[float] = field(default_factory=list)  # per round: measurement → decision wait
    beacons_sent: int = 0
    beacons_received: int = 0
    separation_updates: int = 0  # filtered velocity setpoints sent (the barrier bound)
    lockstep_ticks: int = 0  # physics steps flown in lockstep
    lockstep_beacon_misses: int = 0  # steps flown without a near neighbor's beacon of that step


class NetworkTransport:
    """The node's forwarding table (next hop per session) and sending rates, applied to the radio's
    data plane (the medium's fluid data plane for the simulated radio)."""

    def __init__(self, num_nodes: int, num_sessions: int) -> None:
        self.num_nodes = num_nodes
        self.next_hop = np.full(num_sessions, num_nodes, dtype=np.int64)
        self.set_rate = np.zeros(num_sessions, dtype=np.int8)
        self.source_rate_bps = np.zeros(num_sessions)

    def update(self, next_hop: Any, set_rate: Any, source_rate_bps: Any) -> None:
        hop = np.asarray(next_hop, dtype=np.int64)
        if hop.shape != self.next_hop.shape or ((hop < 0) | (hop > self.num_nodes)).any():
            raise bridge_error("next_hop", hop.tolist(), f"{len(self.next_hop)} node indices in [0, {self.num_nodes}]")
        self.next_hop = hop
        self.set_rate = np.asarray(set_rate, dtype=np.int8)
        self.source_rate_bps = np.asarray(source_rate_bps, dtype=float)

    def apply(self, radio: SimulatedRadio, period: int, samples: bool = False) -> None:
        radio.send_settings(period, self.next_hop, self.set_rate, self.source_rate_bps, samples=samples)


class PpsNode:
    """Wire a policy, a motion driver (or a fixed ground position), a radio and peers together."""

    def __init__(self, decision: DecisionPlane, register: RegisterPlane, radio: SimulatedRadio,
                 peers: PeerEndpoint, driver: MavlinkMotionDriver | None, *, fixed_position_m: Any = None,
                 watchdog: Watchdog | None = None, on_exit: str = "land", position_report_hz: float = 20.0,
                 peer_deadline: float = DEFAULT_PEER_DEADLINE, round_sampling: bool = True,
                 separation: SeparationFilter | None = None,
                 compensation: LatencyCompensation | None = None, lockstep: bool = False,
                 lockstep_physics_hz: float = 20.0, lockstep_wait_s: float = 2.0,
                 lockstep_beacon_wait_s: float = 1.0) -> None:
        if on_exit not in ON_EXIT:
            raise bridge_error("on_exit", on_exit, ON_EXIT)
        if not (isinstance(peer_deadline, (int, float)) and 0.0 <= peer_deadline < 1.0):
            raise bridge_error("peer_deadline", peer_deadline, "a fraction of the control period in [0, 1)")
        if driver is None and fixed_position_m is None:
            raise bridge_error("driver", None, "a motion driver, or fixed_position_m for a ground node")
        self.decision, self.register, self.radio, self.peers, self.driver = decision, register, radio, peers, driver
        spec = decision.spec
        self.spec = spec
        self.watchdog = watchdog or Watchdog()
        self.on_exit = on_exit
        self.inbox = PeerInbox(spec.num_nodes, spec.message_size)
        self.network = NetworkTransport(spec.num_nodes, spec.num_sessions)
        self.stats = NodeStats()
        self.period = -1
        self.safety_state = SAFE_OK
        self.hover_target_m: np.ndarray | None = None
        self.last_peer_s = time.monotonic()
        self._report_every_s = 1.0 / position_report_hz
        self._last_report_s = 0.0
        if fixed_position_m is not None:
            p = np.asarray(fixed_position_m, dtype=float)
            register["LUT_L0"].write_many({"position_m": p, "velocity_mps": np.zeros(3)}, "fixed")
        self.fixed = fixed_position_m is not None
        self.time_scale = 1.0  # vehicle (flight) seconds per wall second: > 1 against sped-up emulators
        self.velocity_until_s = math.inf
        self.peer_deadline = float(peer_deadline)
        self.round_sampling = bool(round_sampling)
        self._waiting: tuple[RadioMeasurement, float, dict[int, bool]] | None = None  # (meas, deadline, hears)
        self._heard_last: set[int] | None = None  # None: no round yet, expect every neighbor in range
        self.decided_period = -1
        self.sample_due_s = math.inf
        self.sample_period = -1
        if separation is not None and not isinstance(separation, SeparationFilter):
            raise bridge_error("separation", type(separation).__name__, "a SeparationFilter or None")
        if separation is not None and separation.index != spec.index:
            raise bridge_error("separation index", separation.index, f"this node's index {spec.index}")
        self.separation = separation
        if compensation is not None and not isinstance(compensation, LatencyCompensation):
            raise bridge_error("compensation", type(compensation).__name__, "a LatencyCompensation or None")
        self.compensation = compensation
        # what the node knows of the others' motion: index -> (position, velocity, wall time it held)
        self.neighbor_state: dict[int, tuple[np.ndarray, np.ndarray, float]] = {}
        self.motion_goal: tuple[str, np.ndarray] | None = None  # ("position", target) or ("velocity", v)
        self.separating = False  # the filter streams velocity setpoints now
        self._last_beacon_s = -math.inf
        self._last_separation_s = -math.inf
        if not isinstance(lockstep, bool):
            raise bridge_error("lockstep", lockstep, (True, False))
        ticks = spec.control_period_s * lockstep_physics_hz if math.isfinite(lockstep_physics_hz) else 0.5
        if lockstep and (lockstep_physics_hz <= 0 or abs(ticks - round(ticks)) > 1e-9 or round(ticks) < 1):
            raise bridge_error("lockstep_physics_hz", lockstep_physics_hz,
                               f"a rate with a whole number of steps in the {spec.control_period_s} s control period")
        if lockstep and (compensation is not None or (driver is not None and separation is None
                         and spec.flight.min_separation_m > 0 and not spec.hold)):
            raise bridge_error("lockstep", lockstep, "True only with the separation filter and without latency "
                               "compensation (the simulation's own flight, step by step)")
        self.lockstep = lockstep
        self.lockstep_physics_hz = float(lockstep_physics_hz)
        self.lockstep_wait_s = float(lockstep_wait_s)  # a decision waits this long for the expected messages
        self.lockstep_beacon_wait_s = float(lockstep_beacon_wait_s)  # a step waits this long for a beacon
        self._lockstep_flight_due = False
        self._lockstep_gone: set[int] = set()  # neighbors given up on this period (a missed beacon)
        # neighbor -> {step: position}: a neighbor may already be a step ahead when its beacons are read
        self.lockstep_positions: dict[int, dict[int, np.ndarray]] = {}

    # --- one period ---------------------------------------------------------------------------
    def wall_period_s(self) -> float:
        return self.spec.control_period_s / self.time_scale

    def on_measurement(self, meas: RadioMeasurement) -> dict[str, Any] | None:
        """Open round ``meas.period``: decide now if every expected peer message is in, else wait for
        them (in `poll_once`) until the peer deadline. Returns the action if it decided now."""
        self.poll_peers()  # everything that arrived while we waited for the radio
        if self.period < 0:  # the mission starts now: the peer watchdog counts from here
            self.last_peer_s = max(self.last_peer_s, time.monotonic())
        slots = np.asarray(meas.network["neighbor_id"], dtype=np.int64)
        in_range = np.asarray(meas.network["neighbor_in_range"], dtype=bool)
        hears = {int(j): bool(r) for j, r in zip(slots, in_range, strict=True)}
        wait_s = self.lockstep_wait_s if self.lockstep else self.peer_deadline * self.wall_period_s()
        self._waiting = (meas, meas.received_s + wait_s, hears)
        return self._decide_if_ready()

    def expected_peers(self, period: int, hears: dict[int, bool]) -> set[int]:
        """The neighbors whose round ``period - 1`` message this round waits for: those in radio range
        now that were heard last round (every one in range before any round was heard)."""
        near = {j for j, ok in hears.items() if ok and j != self.spec.index}
        return near if self._heard_last is None else near & self._heard_last

    def missing_peers(self) -> set[int]:
        if self._waiting is None:
            return set()
        meas, _, hears = self._waiting
        have = {m.sender for m in self.inbox.pending if m.period >= meas.period - 1}
        have |= {int(j) for j in np.flatnonzero(self.inbox.sent_period >= meas.period - 1)}
        return self.expected_peers(meas.period, hears) - have

    def _decide_if_ready(self, now: float | None = None) -> dict[str, Any] | None:
        if self._waiting is None:
            return None
        now = time.monotonic() if now is None else now
        meas, deadline, hears = self._waiting
        missing = self.missing_peers()
        if missing and now < deadline:
            return None
        if missing:
            self.stats.deadline_misses += 1
        self._waiting = None
        self.stats.peer_wait_s.append(now - meas.received_s)
        return self._decide(meas, hears)

    def _decide(self, meas: RadioMeasurement, hears: dict[int, bool]) -> dict[str, Any] | None:
        stamp = self.register.clock()
        for table, values in (("LUT_L1", meas.physical), ("LUT_L3", meas.network), ("LUT_L4", meas.transport)):
            self.register[table].write_many({k: np.asarray(v) for k, v in values.items()}, "radio", stamp)
        self.inbox.deliver(meas.period, hears)
        if self.separation is not None:
            self._learn_from_measurement(meas.network, time.monotonic())
        self._heard_last = {int(j) for j in np.flatnonzero(self.inbox.sent_period == meas.period - 1)}
        self.period = self.decided_period = meas.period
        obs = build_observation(self.spec.observation_space, self.register, self.inbox, meas.period, self.spec.hold,
                                round_period=meas.period - 1 if self.round_sampling else None)
        action = self.decision.decide(obs, meas.period)
        if len(self.stats.rounds) >= ROUND_LOG:
            del self.stats.rounds[0]
        self.stats.rounds.append({
            "period": meas.period, "meas_wall_s": meas.received_s, "decided_wall_s": time.monotonic(),
            "msg_sent_period": self.inbox.sent_period.tolist(), "pending": len(self.inbox.pending),
            "position_m": np.asarray(obs["L0_motion"]["position_m"]).tolist(),
            "target_m": None if action is None else np.asarray(action["position_m"]).tolist(),
            "waited_s": self.stats.peer_wait_s[-1],
            "mode": None if action is None else int(action["motion_mode"]),
            "tx_power_dbm": None if action is None else float(np.asarray(action["tx_power_dbm"]).ravel()[0]),
            "next_hop": None if action is None else np.asarray(action["next_hop"]).tolist(),
            "rate": None if action is None else np.asarray(action["source_rate_bps"]).tolist()})
        if action is not None:
            self.apply(self.solution(), obs)
            self.stats.periods += 1
        else:
            self.stats.decision_failures += 1
        # the period's flight: one control period of vehicle time from now, then the end-of-period sample
        self.sample_due_s, self.sample_period = time.monotonic() + self.wall_period_s(), meas.period
        if self.lockstep:  # flown step by step in `poll_once`, then sampled (a ground node samples now)
            self._lockstep_flight_due = self.driver is not None
            self.sample_due_s = math.inf if self.driver is not None else time.monotonic()
        return action

    def solution(self) -> dict[str, Any]:
        """The current solution, read back from LUT_S0…S4 (what the data plane applies)."""
        return {k: self.register[table].get(k) for table, keys in SOLUTION_LAYOUT.items() for k in keys}

    def apply(self, action: dict[str, Any], obs: dict[str, Any]) -> None:
        """The data plane: motion, radio, network/transport, peers."""
        if self.safety_state == SAFE_OK:
            self._apply_motion(action, obs)
        # the message goes out before the settings, so that it is in the air before the period closes
        self.peers.send(self.period, np.asarray(action["message"], dtype=np.float32))
        self.radio.set_tx_power_dbm(float(np.asarray(action["tx_power_dbm"]).ravel()[0]))
        self.network.update(action["next_hop"], action["set_rate"], action["source_rate_bps"])
        self.network.apply(self.radio, self.period, samples=self.round_sampling)

    def _apply_motion(self, action: dict[str, Any], obs: dict[str, Any]) -> None:
        if self.driver is None:
            return
        mode = int(action["motion_mode"])
        self.velocity_until_s = math.inf
        here = np.asarray(obs["L0_motion"]["position_m"], dtype=float)
        net = obs["L3_network"]
        near = np.asarray(net["neighbor_position_m"], dtype=float)[np.asarray(net["neighbor_in_range"], dtype=bool)]
        sep = self.spec.flight.min_separation_m
        # with the on-board separation filter the targets are the simulation's (it keeps no target rule:
        # its barrier keeps the separation); without it targets are moved out of the neighbors' balls
        keep = (lambda t: np.asarray(t, dtype=float)) if self.separation is not None else (
            lambda t: keep_separation(t, near, sep))
        if self.spec.hold or mode == MOTION_HOVER:
            if self.hover_target_m is None:
                self.hover_target_m = here
            target = self.hover_target_m if self.spec.hold else self._compensate(keep(self.hover_target_m), obs)
            self._set_goal("position", target)
        elif mode == MOTION_POSITION:
            self.hover_target_m = None
            self._set_goal("position", self._compensate(keep(action["position_m"]), obs))
        elif mode == MOTION_VELOCITY:
            # "this velocity for one control period" (the environment's meaning): streamed until the
            # period is over, then the vehicle holds where it is, so a late or lost next decision never
            # lets it run on
            self.hover_target_m = None
            self._set_goal("velocity", action["velocity_mps"])
            if not self.lockstep:  # (in lockstep the period's flight ends it)
                self.velocity_until_s = time.monotonic() + self.spec.control_period_s / self.time_scale
            return
        tel = self.driver.telemetry
        if tel is not None:
            self.stats.telemetry_age_at_setpoint_s.append(time.monotonic() - tel.received_s)

    def _compensate(self, target: np.ndarray, obs: dict[str, Any]) -> np.ndarray:
        """The target moved to make up for the decision's latency (`LatencyCompensation`), where the
        decision observed the round's sample and the separation barrier does not bind now (the
        prediction knows no neighbor); else the target itself."""
        c = self.compensation
        if c is None or self.driver is None or self.register["LUT_L0"].get("round_period", default=None) \
                != self.period - 1:
            return target
        now_motion = self.own_motion()
        if now_motion is None:
            return target
        goal = self.driver.guard.position(target)
        if self.separation is not None:  # the prediction knows no neighbor: not while the barrier binds
            near = self.separation.near(now_motion[0], self.neighbor_positions(), ACTIVATION_MARGIN_M)
            if near:
                current = self.neighbor_positions()
                command = self.separation.position_command(now_motion[0], goal)
                if not np.allclose(self.separation.filter(now_motion[0], command, {j: current[j] for j in near}),
                                   command, rtol=0.0, atol=1e-6):
                    return target
        l0 = obs["L0_motion"]
        out = c.target(np.asarray(l0["position_m"], dtype=float), np.asarray(l0["velocity_mps"], dtype=float),
                       now_motion[0], now_motion[1], goal)
        if self.stats.rounds and self.stats.rounds[-1]["period"] == self.period:
            self.stats.rounds[-1]["compensated_target_m"] = out.tolist()
        return out

    def _set_goal(self, kind: str, value: Any) -> None:
        """The motion the node wants (the guard's position target or velocity): sent as such, or, while
        the separation filter is active, as the filtered velocity command toward it."""
        goal = (kind, np.array(value, dtype=float))
        self.motion_goal = goal
        if self.driver is None:
            return
        if not self.lockstep and self.separation_step(force=True):
            return
        self._send_goal()

    def _send_goal(self) -> None:
        """The motion goal itself to the vehicle (a position target or a velocity)."""
        assert self.driver is not None and self.motion_goal is not None
        kind, value = self.motion_goal
        if kind == "position":
            self.driver.set_position_target(value)
        else:
            self.driver.set_velocity_target(value)

    # --- the on-board separation filter ---------------------------------------------------------
    def own_motion(self, now: float | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """The vehicle's position and velocity now: its last telemetry moved on by its velocity."""
        tel = None if self.driver is None else self.driver.telemetry
        if tel is None:
            return None
        now = time.monotonic() if now is None else now
        age_s = min(max(now - tel.received_s, 0.0), MAX_EXTRAPOLATION_S)
        v = np.asarray(tel.velocity_mps, dtype=float)
        return np.asarray(tel.position_m, dtype=float) + v * (age_s * self.time_scale), v

    def neighbor_positions(self, now: float | None = None) -> dict[int, np.ndarray]:
        """Every other node's position as this node knows it now: its latest beacon (moved on by the
        beacon's velocity; as sent, in lockstep) or the position in the last radio measurement."""
        now = time.monotonic() if now is None else now
        out = {}
        for j, (p, v, t) in self.neighbor_state.items():
            age_s = 0.0 if self.lockstep else min(max(now - t, 0.0), MAX_BEACON_EXTRAPOLATION_S)
            out[j] = p + v * (age_s * self.time_scale)
        return out

    def _learn_from_measurement(self, network: dict[str, Any], now: float) -> None:
        """Neighbor positions from the radio measurement (kept where a beacon is fresher)."""
        ids = np.asarray(network["neighbor_id"], dtype=np.int64).ravel()
        pos = np.asarray(network["neighbor_position_m"], dtype=float).reshape(-1, 3)
        heard = np.asarray(network["neighbor_in_range"], dtype=bool).ravel()  # others' positions read zero
        for j, p, ok in zip(ids, pos, heard, strict=True):
            j = int(j)
            if not ok or j == self.spec.index or not 0 <= j < self.spec.num_nodes or not np.isfinite(p).all():
                continue
            old = self.neighbor_state.get(j)
            if old is None or now - old[2] > 2.0 / BEACON_HZ:
                self.neighbor_state[j] = (p.copy(), np.zeros(3), now)

    def beacon_range_m(self) -> float:
        """Neighbors within this distance get beacons: the barrier's reach plus the most two vehicles
        can close in one control period (their positions from the radio are a period old)."""
        assert self.separation is not None
        return (self.separation.reach_m + ACTIVATION_MARGIN_M
                + 2.0 * self.spec.flight.max_speed_mps * self.spec.control_period_s)

    def send_beacon(self, now: float | None = None) -> None:
        """Position beacon (position, velocity now) to the neighbors near enough to need it."""
        if self.separation is None or self.fixed or self.driver is None:
            return
        now = time.monotonic() if now is None else now
        if now - self._last_beacon_s < 1.0 / BEACON_HZ:
            return
        own = self.own_motion(now)
        if own is None:
            return
        p, v = own
        reach = self.beacon_range_m()
        to = [j for j, q in self.neighbor_positions(now).items() if float(np.linalg.norm(q - p)) < reach]
        self._last_beacon_s = now
        if to:
            self.peers.send(self.decided_period, np.concatenate([p, v]).astype(np.float32), kind="beacon", to=to)
            self.stats.beacons_sent += 1

    def separation_step(self, force: bool = False, now: float | None = None) -> bool:
        """While the barrier binds (a neighbor near enough that the simulation's filter changes the
        command): stream the filtered velocity command toward the motion goal (True); else (back to)
        the goal itself, flown by the autopilot's own position loop (False)."""
        f = self.separation
        if f is None or self.driver is None or self.spec.hold or self.motion_goal is None:
            return False
        if self.safety_state != SAFE_OK or self.period < 0:
            return False
        now = time.monotonic() if now is None else now
        if not force and now - self._last_separation_s < 0.5 / BEACON_HZ:
            return self.separating
        self._last_separation_s = now
        own = self.own_motion(now)
        if own is None:
            return False
        p, _ = own
        neighbors = self.neighbor_positions(now)
        near = f.near(p, neighbors, ACTIVATION_MARGIN_M)
        return self._stream_barrier(self._barrier_command(p, neighbors, near, 1e-6) if near else None, force)

    def _barrier_command(self, p: np.ndarray, neighbors: dict[int, np.ndarray], near: list[int],
                         atol: float) -> np.ndarray | None:
        """The filtered velocity command toward the motion goal where the barrier (against ``near``)
        changes the command by more than ``atol``; else None."""
        f, d = self.separation, self.driver
        assert f is not None and d is not None and self.motion_goal is not None
        kind, value = self.motion_goal
        command = f.position_command(p, d.guard.position(value)) if kind == "position" else d.guard.velocity(value, p)
        filtered = f.filter(p, command, {j: neighbors[j] for j in near})
        return None if np.allclose(filtered, command, rtol=0.0, atol=atol) else filtered

    def _stream_barrier(self, safe: np.ndarray | None, force: bool = False) -> bool:
        """The filtered velocity while the barrier binds (True); else (back to) the goal itself."""
        assert self.driver is not None
        if safe is None:
            if self.separating and not force:  # the barrier let go: the goal itself again
                self._send_goal()
            self.separating = False
            return False
        self.separating = True
        self.stats.separation_updates += 1
        self.driver.set_velocity_target(safe)
        return True

    # --- safety ---------------------------------------------------------------------------------
    def check_safety(self) -> str:
        now = time.monotonic()
        if self.period < 0:
            return self.safety_state  # not flying the mission yet
        hb_age = 0.0 if self.driver is None else self.driver.heartbeat_age_s()
        state = self.watchdog.check(now, hb_age, now - self.last_peer_s, self.register["LUT_S0"].age_s("position_m"))
        if state != self.safety_state:
            self.stats.failsafe_events.append((now, state, self.watchdog.reason))
            self._enter(state)
        return self.safety_state

    def _enter(self, state: str) -> None:
        if self.driver is None:
            self.safety_state = state
            return
        try:
            if state == SAFE_HOLD:
                self.driver.hold()
            elif state == SAFE_LAND:
                self.driver.land()
            elif state == SAFE_OK and self.safety_state == SAFE_HOLD:
                self.driver.start_external_control(proof_s=1.2)
            elif state == SAFE_OK:
                return  # once landing, a node does not take off again by itself
        except BridgeError:
            return  # the vehicle did not take the command (e.g. its link is down): try again next check
        self.safety_state = state

    # --- the loop -------------------------------------------------------------------------------
    def report_position(self) -> None:
        """The position stream to the medium (until the first end-of-period sample, with round sampling)."""
        now = time.monotonic()
        if now - self._last_report_s < self._report_every_s or (self.round_sampling and self.sample_period >= 0
                                                                and self.sample_due_s == math.inf):
            return
        l0 = self.register["LUT_L0"]
        p, v = l0.get("position_m", default=None), l0.get("velocity_mps", default=None)
        if p is not None and v is not None:
            self.radio.report_position(p, v)
            self._last_report_s = now

    def sample_round(self, now: float | None = None) -> None:
        """At the end of the period's flight: the vehicle's position and velocity become the round's
        motion state (LUT_L0 ``round_*``: what the next decision observes) and go to the medium,
        tagged with the period (the medium steps the air at these positions)."""
        now = time.monotonic() if now is None else now
        if not self.round_sampling or now < self.sample_due_s:
            return
        due, self.sample_due_s = self.sample_due_s, math.inf
        if self.stats.rounds and self.stats.rounds[-1]["period"] == self.sample_period:
            self.stats.rounds[-1]["sample_late_s"] = now - due
        l0 = self.register["LUT_L0"]
        p, v = l0.get("position_m", default=None), l0.get("velocity_mps", default=None)
        if p is None or v is None:
            return
        tel = None if self.driver is None else self.driver.telemetry
        if tel is not None:
            # the position at the sample instant, however late this loop got to it: the last report
            # moved on (or back, if it came after the instant) by its velocity
            dt_s = min(max(due - tel.received_s, -MAX_EXTRAPOLATION_S), MAX_EXTRAPOLATION_S)
            p = np.asarray(tel.position_m, dtype=float) + np.asarray(tel.velocity_mps, dtype=float) * (
                dt_s * self.time_scale)
            v = np.asarray(tel.velocity_mps, dtype=float)
        l0.write_many({"round_position_m": p, "round_velocity_mps": v, "round_period": self.sample_period}, "round")
        self.radio.report_position(p, v, self.sample_period)

    def poll_peers(self, timeout_s: float = 0.0) -> None:
        for m in self.peers.poll(timeout_s):
            if m.kind == "beacon":
                if m.values.shape in ((6,), (7,)):  # (position, velocity[, lockstep step])
                    self.neighbor_state[m.sender] = (m.values[:3].astype(float), m.values[3:6].astype(float),
                                                     time.monotonic())
                    self.stats.beacons_received += 1
                    if m.values.shape == (7,):
                        step = int(m.values[6])
                        held = self.lockstep_positions.setdefault(m.sender, {})
                        held[step] = m.values[:3].astype(float)
                        for old in [k for k in held if k < step - LOCKSTEP_STEPS_KEPT]:
                            del held[old]
                self.last_peer_s = time.monotonic()
                continue
            if m.period < self.decided_period:
                self.stats.late_messages += 1  # missed its round: used in the next one (deliver keeps it)
            self.inbox.offer(m)
            self.last_peer_s = time.monotonic()

    def end_velocity_period(self) -> None:
        """A velocity action lasts one control period: then hold the position reached."""
        if time.monotonic() < self.velocity_until_s or self.driver is None or self.driver.telemetry is None:
            return
        self.velocity_until_s = math.inf
        if self.safety_state == SAFE_OK:
            self._set_goal("position", self.driver.guard.position(self.driver.telemetry.position_m))

    # --- lockstep -------------------------------------------------------------------------------
    def fly_lockstep_period(self) -> None:
        """The decided period's flight, one physics step at a time, then the end-of-period sample."""
        self._lockstep_flight_due = False
        d = self.driver
        assert d is not None
        ticks = round(self.spec.control_period_s * self.lockstep_physics_hz)
        tel = d.telemetry
        self._lockstep_gone = set()
        try:
            for s in range(ticks):
                if tel is not None and self.separation is not None and not self.spec.hold:
                    self._lockstep_separation(self.decided_period * ticks + s, tel, self._filters_in_lockstep())
                tel = d.lockstep_step(1.0 / self.lockstep_physics_hz)
                self.stats.lockstep_ticks += 1
        except BridgeError as err:  # the vehicle stopped answering: the watchdog decides what follows
            self.stats.failsafe_events.append((time.monotonic(), "lockstep", str(err)))
            tel = d.telemetry
        if tel is None:
            return
        if self.motion_goal is not None and self.motion_goal[0] == "velocity" and self.safety_state == SAFE_OK:
            self._set_goal("position", d.guard.position(tel.position_m))  # a velocity lasts one period
        l0 = self.register["LUT_L0"]
        p, v = np.asarray(tel.position_m, dtype=float), np.asarray(tel.velocity_mps, dtype=float)
        l0.write_many({"round_position_m": p, "round_velocity_mps": v, "round_period": self.sample_period}, "round")
        self.radio.report_position(p, v, self.sample_period)

    def _filters_in_lockstep(self) -> bool:
        return (self.separation is not None and not self.spec.hold and self.motion_goal is not None
                and self.safety_state == SAFE_OK and self.period >= 0)

    def _lockstep_separation(self, tick: int, tel: Any, filtering: bool = True) -> None:
        """Step ``tick``: beacon out (always: a holding neighbor still moves), the near free neighbors'
        beacons of this step in, then (``filtering``) the barrier on the command: velocity setpoint
        while it binds, else the goal itself."""
        f = self.separation
        assert f is not None and self.driver is not None
        p = np.asarray(tel.position_m, dtype=float)
        distance = {j: float(np.linalg.norm(q - p)) for j, q in self.neighbor_positions().items()
                    if f.free[j] and j != self.spec.index}  # to the free neighbors, as last known
        reach = self.beacon_range_m()
        to = [j for j, dist in distance.items() if dist < reach]
        if to:
            payload = np.concatenate([p, tel.velocity_mps, [tick]]).astype(np.float32)
            self.peers.send(self.decided_period, payload, kind="beacon", to=to)
            self.stats.beacons_sent += 1
        wait_for = {j for j, dist in distance.items()
                    if dist < f.reach_m + ACTIVATION_MARGIN_M and j not in self._lockstep_gone}
        deadline = time.monotonic() + self.lockstep_beacon_wait_s
        while missing := {j for j in wait_for if max(self.lockstep_positions.get(j, {}), default=-1) < tick}:
            if time.monotonic() > deadline:  # (a neighbor that stopped: the mission ended, or it failed)
                self.stats.lockstep_beacon_misses += len(missing)
                self._lockstep_gone |= missing
                break
            self.poll_peers(timeout_s=0.002)
        if not filtering or self.motion_goal is None:
            return
        neighbors = self.neighbor_positions()
        for j, held in self.lockstep_positions.items():  # each neighbor where it was at this very step
            at = max((k for k in held if k <= tick), default=None)
            if at is not None and j in neighbors:
                neighbors[j] = held[at]
        # always filtered (walls too), as the simulation filters every command
        self._stream_barrier(self._barrier_command(p, neighbors, f.near(p, neighbors), 1e-9))

    def poll_once(self, timeout_s: float = 0.01) -> None:
        if self._lockstep_flight_due:
            self.fly_lockstep_period()
        self.end_velocity_period()
        self.sample_round()
        self.poll_peers()
        if self.separation is not None and not self.lockstep:
            self.send_beacon()
            self.separation_step()
            timeout_s = min(timeout_s, 0.5 / BEACON_HZ)
        self.report_position()
        if self._waiting is not None:  # a round waits for peer messages: poll briefly, keep the timers
            self._decide_if_ready()
            timeout_s = min(timeout_s, 0.001)
        timeout_s = min(timeout_s, max(0.0, self.sample_due_s - time.monotonic()))
        meas = self.radio.measure(timeout_s)
        if meas is not None and meas.period > max(self.period, self._waiting[0].period if self._waiting else -1):
            if self._waiting is not None:  # the next round opened before this one decided: decide it now
                self._waiting = (self._waiting[0], -math.inf, self._waiting[2])
                self._decide_if_ready()
            self.on_measurement(meas)
        self.check_safety()

    def run(self, max_wall_s: float = math.inf) -> None:
        start = time.monotonic()
        while not self.radio.ended and time.monotonic() - start < max_wall_s:
            self.poll_once()

    def shutdown(self) -> None:
        """Land (or hand back to the autopilot's hold mode) and close everything."""
        d = self.driver
        if d is not None and self.lockstep:  # the vehicle's clock back to wall time, so it can land
            with contextlib.suppress(BridgeError):
                d.lockstep_release()
        if d is not None and d.personality is not None:
            want = LAND_MODE[d.personality] if self.on_exit == "land" else HOLD_MODE[d.personality]
            for _ in range(3):
                try:
                    d.land() if self.on_exit == "land" else d.hold()
                    break
                except BridgeError:
                    continue
            deadline = time.monotonic() + 2.0
            while d.mode != want and time.monotonic() < deadline:  # wait for the autopilot to report it
                time.sleep(0.02)
        self.act_times()

    def act_times(self) -> None:
        self.stats.act_time_s = list(self.decision.act_time_s)
        self.stats.decision_failures = self.decision.failures

    def status(self, ready_s: float | None = None) -> dict[str, Any]:
        """The node's counters, as the launcher and the tests read them (JSON-ready)."""
        c = self.peers.codec.counters
        d = self.driver
        return {
            "agent": self.spec.agent, "periods": self.stats.periods, "ready_s": ready_s,
            "decision_failures": self.decision.failures, "failsafe_events": self.stats.failsafe_events,
            "act_time_s": list(self.decision.act_time_s),
            "telemetry_age_at_setpoint_s": self.stats.telemetry_age_at_setpoint_s,
            "peer": {k: getattr(c, k) for k in ("accepted", "malformed", "unknown", "forged", "replayed", "stale",
                                                "sent", "lost_injected")},
            "inbox_out_of_range": self.inbox.out_of_range, "rounds": self.stats.rounds,
            "late_messages": self.stats.late_messages, "deadline_misses": self.stats.deadline_misses,
            "peer_wait_s": self.stats.peer_wait_s,
            "separation": None if self.separation is None else {
                "beacons_sent": self.stats.beacons_sent, "beacons_received": self.stats.beacons_received,
                "updates": self.stats.separation_updates},
            "lockstep": None if not self.lockstep else {
                "ticks": self.stats.lockstep_ticks, "beacon_misses": self.stats.lockstep_beacon_misses,
                "clock_jumps": d.lockstep_clock_jumps if d else 0},
            "setpoints_sent": d.setpoints_sent if d else 0, "mavlink_received": d.messages_received if d else 0,
            "mavlink_bad_packets": d.link.bad_packets if d else 0, "final_mode": d.mode if d else "",
        }

    def close(self) -> None:
        if self.driver is not None:
            self.driver.close()
        self.radio.close()
        self.peers.close()
