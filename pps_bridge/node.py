"""One drone's Programmable Protocol Stack: the decision loop that ties its parts together.

Per control period (the radio medium's measurement for period k opens it):

1. the radio measurement goes to LUT_L1/L3/L4, the peers' messages to the inbox (delivered by the
   environment's rule), the vehicle's telemetry is already in LUT_L0 (the motion driver's thread);
2. the decision plane builds the observation (the environment's exact form), runs the policy and
   writes LUT_S0…S4;
3. the data plane applies them: motion to the vehicle (`MotionControl`: separation, latency
   compensation, then the driver's geofence and speed guard) while the `Supervisor` lets the node
   command, tx power to the radio, next hops and source rates to the network/transport layer, the
   message to the peers.

The parts, one concern each: `Supervisor` (who flies the vehicle: failsafes, a pilot taking over),
`MotionControl` (motion with separation), `Neighbors` (beacons and the neighbor table),
`LockstepClock` (a period flown step by step against a lockstep emulator), `NetworkTransport`
(next hops and rates). A round waits (up to ``peer_deadline`` of the control period) for the last
round's messages of the neighbors heard then; a late one counts in the next round. On exit the node
lands or hands control back to the autopilot's hold mode (``on_exit``), unless a pilot has it.

Lockstep (``lockstep=True``): after each decision the node flies the period itself and samples the
vehicle exactly at the period's end; each decision waits for every expected peer message (up to
``lockstep_wait_s``). The bridge then flies the simulation's trajectory (up to float32 telemetry).
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from typing import Any

import numpy as np

from pps_bridge.decision import SOLUTION_LAYOUT, DecisionPlane
from pps_bridge.errors import BridgeError, bridge_error
from pps_bridge.lockstep_clock import LockstepClock
from pps_bridge.modes import HOLD_MODE, LAND_MODE
from pps_bridge.motion import MAX_EXTRAPOLATION_S, MotionControl
from pps_bridge.motion_driver import MavlinkMotionDriver
from pps_bridge.neighbors import BEACON_HZ, Neighbors
from pps_bridge.node_stats import NodeStats
from pps_bridge.observation import PeerInbox, build_observation
from pps_bridge.oplog import log_event
from pps_bridge.peer import PeerEndpoint
from pps_bridge.radio import RadioMeasurement, SimulatedRadio
from pps_bridge.register import RegisterPlane
from pps_bridge.safety import SAFE_OK, LatencyCompensation, SeparationFilter, Watchdog
from pps_bridge.supervisor import SAFE_PILOT, Supervisor
from pps_bridge.transport import NetworkTransport

ON_EXIT = ("land", "hold")
ROUND_LOG = 1000  # the last rounds' records kept in the status
DEFAULT_PEER_DEADLINE = 0.25  # the decision waits at most this fraction of the control period for peer messages
SHUTDOWN_WAIT_S = 3.0  # at exit, wall seconds the node waits for the vehicle to show the landing (or hold)
log = logging.getLogger("pps_bridge.node")
__all__ = ["DEFAULT_PEER_DEADLINE", "ON_EXIT", "NetworkTransport", "NodeStats", "PpsNode"]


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
        spec = decision.spec
        _check_options(spec, driver, fixed_position_m, on_exit, peer_deadline, separation, compensation, lockstep,
                       lockstep_physics_hz)
        self.decision, self.register, self.radio, self.peers, self.driver = decision, register, radio, peers, driver
        self.spec = spec
        self.on_exit = on_exit
        self.inbox = PeerInbox(spec.num_nodes, spec.message_size)
        self.network = NetworkTransport(spec.num_nodes, spec.num_sessions)
        self.stats = NodeStats()
        self.supervisor = Supervisor(driver, watchdog or Watchdog(), self.stats)
        self.neighbors = Neighbors(spec.index, spec.num_nodes, lockstep)
        self.motion = MotionControl(spec, driver, self.neighbors, self.stats, register,
                                    lambda: self.supervisor.commanding, separation=separation,
                                    compensation=compensation, lockstep=lockstep)
        self.lockstep = lockstep
        self.clock = LockstepClock(self.motion, self.neighbors, peers, radio, self.stats, self.poll_peers,
                                   lockstep_physics_hz, lockstep_beacon_wait_s) if lockstep else None
        self.lockstep_wait_s = float(lockstep_wait_s)  # a decision waits this long for the expected messages
        self._lockstep_released = False
        self.period = -1
        self.last_peer_s = time.monotonic()
        self._report_every_s = 1.0 / position_report_hz
        self._last_report_s = 0.0
        if fixed_position_m is not None:
            p = np.asarray(fixed_position_m, dtype=float)
            register["LUT_L0"].write_many({"position_m": p, "velocity_mps": np.zeros(3)}, "fixed")
        self.fixed = fixed_position_m is not None
        self._time_scale = 1.0
        self.peer_deadline = float(peer_deadline)
        self.round_sampling = bool(round_sampling)
        self._waiting: tuple[RadioMeasurement, float, dict[int, bool]] | None = None  # (meas, deadline, hears)
        self._heard_last: set[int] | None = None  # None: no round yet, expect every neighbor in range
        self.decided_period = -1
        self.sample_due_s = math.inf
        self.sample_period = -1
        self.exit_reason = ""
        self.takeover = False  # the vehicle was already flying when this node started (a restart)

    @property
    def time_scale(self) -> float:
        """Vehicle (flight) seconds per wall second: > 1 against sped-up emulators."""
        return self._time_scale

    @time_scale.setter
    def time_scale(self, value: float) -> None:
        self._time_scale = self.motion.time_scale = self.neighbors.time_scale = float(value)

    @property
    def safety_state(self) -> str:
        return self.supervisor.state

    @property
    def finished(self) -> bool:
        """The mission is over for this node: the medium ended it, or a failsafe landing is done."""
        if self.radio.ended:
            self.exit_reason = self.exit_reason or "mission ended"
        elif self.supervisor.finished():
            self.exit_reason = self.exit_reason or f"failsafe landing done ({self.supervisor.reason})"
        return bool(self.exit_reason)

    # --- one period ---------------------------------------------------------------------------
    def wall_period_s(self) -> float:
        return self.spec.control_period_s / self.time_scale

    def on_measurement(self, meas: RadioMeasurement) -> dict[str, Any] | None:
        """Open round ``meas.period``: decide now if every expected peer message is in, else wait for
        them (in `poll_once`) until the peer deadline. Returns the action if it decided now."""
        self.poll_peers()  # everything that arrived while we waited for the radio
        if self.period < 0:  # the mission starts now: the peer watchdog counts from here
            self.last_peer_s = max(self.last_peer_s, time.monotonic())
            self.supervisor.take_control()
            log_event(log, logging.INFO, "mission_start", agent=self.spec.agent, period=meas.period)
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
        if self.motion.separation is not None:
            self.neighbors.learn_from_measurement(meas.network, time.monotonic())
        self._heard_last = {int(j) for j in np.flatnonzero(self.inbox.sent_period == meas.period - 1)}
        self.period = self.decided_period = self.motion.mission_period = meas.period
        obs = build_observation(self.spec.observation_space, self.register, self.inbox, meas.period, self.spec.hold,
                                round_period=meas.period - 1 if self.round_sampling else None)
        action = self.decision.decide(obs, meas.period)
        self._record_round(meas, obs, action)
        if action is not None:
            self.apply(self.solution(), obs)
            self.stats.periods += 1
        else:
            self.stats.decision_failures += 1
        log_event(log, logging.DEBUG, "decided", period=meas.period, ok=action is not None,
                  state=self.supervisor.state, waited_s=round(self.stats.peer_wait_s[-1], 4))
        # the period's flight: one control period of vehicle time from now, then the end-of-period sample
        self.sample_due_s, self.sample_period = time.monotonic() + self.wall_period_s(), meas.period
        if self.clock is not None:  # flown step by step in `poll_once`, then sampled (a ground node samples now)
            self.clock.flight_due = self.driver is not None
            self.sample_due_s = math.inf if self.driver is not None else time.monotonic()
        return action

    def _record_round(self, meas: RadioMeasurement, obs: dict[str, Any], action: dict[str, Any] | None) -> None:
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

    def solution(self) -> dict[str, Any]:
        """The current solution, read back from LUT_S0…S4 (what the data plane applies)."""
        return {k: self.register[table].get(k) for table, keys in SOLUTION_LAYOUT.items() for k in keys}

    def apply(self, action: dict[str, Any], obs: dict[str, Any]) -> None:
        """The data plane: motion (while the node commands), radio, network/transport, peers."""
        if self.supervisor.commanding:
            self.motion.apply(action, obs, self.period)
        # the message goes out before the settings, so that it is in the air before the period closes
        self.peers.send(self.period, np.asarray(action["message"], dtype=np.float32))
        self.radio.set_tx_power_dbm(float(np.asarray(action["tx_power_dbm"]).ravel()[0]))
        self.network.update(action["next_hop"], action["set_rate"], action["source_rate_bps"])
        self.network.apply(self.radio, self.period, samples=self.round_sampling)

    # --- supervision ------------------------------------------------------------------------------
    def check_safety(self) -> str:
        """The supervisor's verdict this cycle (nothing before the mission starts)."""
        if self.period < 0:
            return self.supervisor.state
        now = time.monotonic()
        state = self.supervisor.check(now, now - self.last_peer_s, self.register["LUT_S0"].age_s("position_m"))
        if self.lockstep and self.driver is not None and state != SAFE_OK and not self._lockstep_released:
            # the pilot or the autopilot's failsafe flies on wall time: the vehicle's clock back to it
            self._lockstep_released = True
            with contextlib.suppress(BridgeError):
                self.driver.lockstep_release()
        elif state == SAFE_OK:
            self._lockstep_released = False
        return state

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
            now = time.monotonic()
            if m.kind == "beacon":
                if self.neighbors.on_beacon(m.sender, m.values, now):
                    self.stats.beacons_received += 1
                self.last_peer_s = now
                continue
            if m.period < self.decided_period:
                self.stats.late_messages += 1  # missed its round: used in the next one (deliver keeps it)
            self.inbox.offer(m)
            self.last_peer_s = now

    def send_beacon(self) -> None:
        """Position beacon (position, velocity now) to the neighbors near enough to need it."""
        if self.motion.separation is None or self.fixed or self.driver is None:
            return
        own = self.motion.own_motion()
        if own is not None and self.neighbors.send_beacon(self.peers, self.decided_period, own[0], own[1],
                                                          self.motion.beacon_range_m(), time.monotonic()):
            self.stats.beacons_sent += 1

    def poll_once(self, timeout_s: float = 0.01) -> None:
        if self.clock is not None and self.clock.flight_due:
            if self._lockstep_released:  # not flown by the node now: sampled where the vehicle is
                self.clock.flight_due = False
                self.sample_due_s = time.monotonic()
            else:
                self.clock.fly_period(self.decided_period)
        self.motion.end_velocity_period()
        self.sample_round()
        self.poll_peers()
        if self.motion.separation is not None and not self.lockstep:
            self.send_beacon()
            self.motion.separation_step()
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
        while not self.finished and time.monotonic() - start < max_wall_s:
            self.poll_once()

    def shutdown(self, wait_s: float = SHUTDOWN_WAIT_S) -> None:
        """Land (or hand back to the autopilot's hold mode) and wait up to ``wait_s`` for the vehicle to
        show it; a vehicle a pilot took over is left to the pilot."""
        d = self.driver
        if d is not None and self.lockstep and not self._lockstep_released and d.heartbeat_age_s() < 3.0:
            with contextlib.suppress(BridgeError):  # the vehicle's clock back to wall time, so it can land
                d.lockstep_release()
        if d is not None and d.personality is not None:
            if self.supervisor.state == SAFE_PILOT:
                log_event(log, logging.WARNING, "shutdown_left_to_pilot", mode=d.mode)
            else:
                want = LAND_MODE[d.personality] if self.on_exit == "land" else HOLD_MODE[d.personality]
                d.stop_streaming()
                deadline, next_try = time.monotonic() + wait_s, 0.0
                while d.mode != want and time.monotonic() < deadline:  # asked again until the autopilot shows it
                    if time.monotonic() >= next_try:
                        d.request_mode(want)
                        next_try = time.monotonic() + 0.5
                    time.sleep(0.02)
                log_event(log, logging.INFO if d.mode == want else logging.ERROR, "shutdown", want=want, mode=d.mode)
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
            "state": self.supervisor.state, "reason": self.supervisor.reason, "exit_reason": self.exit_reason,
            "vehicle_lost": self.supervisor.vehicle_lost, "takeover": self.takeover,
            "mode_requests": self.stats.mode_requests,
            "decision_failures": self.decision.failures, "failsafe_events": self.stats.failsafe_events,
            "act_time_s": list(self.decision.act_time_s),
            "telemetry_age_at_setpoint_s": self.stats.telemetry_age_at_setpoint_s,
            "peer": {k: getattr(c, k) for k in ("accepted", "malformed", "unknown", "forged", "replayed", "stale",
                                                "rate_limited", "implausible", "restarts", "sent",
                                                "lost_injected")},
            "inbox_out_of_range": self.inbox.out_of_range, "rounds": self.stats.rounds,
            "late_messages": self.stats.late_messages, "deadline_misses": self.stats.deadline_misses,
            "peer_wait_s": self.stats.peer_wait_s,
            "separation": None if self.motion.separation is None else {
                "beacons_sent": self.stats.beacons_sent, "beacons_received": self.stats.beacons_received,
                "updates": self.stats.separation_updates},
            "lockstep": None if not self.lockstep else {
                "ticks": self.stats.lockstep_ticks, "beacon_misses": self.stats.lockstep_beacon_misses,
                "clock_jumps": d.lockstep_clock_jumps if d else 0},
            "setpoints_sent": d.setpoints_sent if d else 0, "mavlink_received": d.messages_received if d else 0,
            "mavlink_bad_packets": d.link.bad_packets if d else 0, "final_mode": d.mode if d else "",
            "mavlink_foreign": None if d is None else {"datagrams": d.link.foreign_datagrams,
                                                       "frames": d.link.foreign_frames, "pins": d.link.pins,
                                                       "signing_rejected": d.link.signing_rejected},
        }

    def close(self) -> None:
        if self.driver is not None:
            self.driver.close()
        self.radio.close()
        self.peers.close()


def _check_options(spec: Any, driver: Any, fixed_position_m: Any, on_exit: str, peer_deadline: float,
                   separation: Any, compensation: Any, lockstep: Any, lockstep_physics_hz: float) -> None:
    """Refuse a node that cannot work, naming the field."""
    if on_exit not in ON_EXIT:
        raise bridge_error("on_exit", on_exit, ON_EXIT)
    if not (isinstance(peer_deadline, (int, float)) and 0.0 <= peer_deadline < 1.0):
        raise bridge_error("peer_deadline", peer_deadline, "a fraction of the control period in [0, 1)")
    if driver is None and fixed_position_m is None:
        raise bridge_error("driver", None, "a motion driver, or fixed_position_m for a ground node")
    if separation is not None and not isinstance(separation, SeparationFilter):
        raise bridge_error("separation", type(separation).__name__, "a SeparationFilter or None")
    if separation is not None and separation.index != spec.index:
        raise bridge_error("separation index", separation.index, f"this node's index {spec.index}")
    if compensation is not None and not isinstance(compensation, LatencyCompensation):
        raise bridge_error("compensation", type(compensation).__name__, "a LatencyCompensation or None")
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
