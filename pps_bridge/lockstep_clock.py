"""The lockstep clock: the node flies each decided period itself, one physics step at a time.

Against emulators started with ``--lockstep`` (`MavlinkMotionDriver.lockstep_step`): per step, a
position beacon tagged with the step goes to the near free neighbors, their beacons of that same step
come in (waiting up to ``beacon_wait_s``; a neighbor that does not answer is given up on for the rest
of the period), and the barrier filters the command with those positions, as the simulation's filter
does every physics step. After the last step the vehicle is sampled exactly at the period's end.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from pps_bridge.errors import BridgeError
from pps_bridge.motion import MotionControl
from pps_bridge.neighbors import ACTIVATION_MARGIN_M, Neighbors
from pps_bridge.node_stats import NodeStats
from pps_bridge.peer import PeerEndpoint
from pps_bridge.radio import SimulatedRadio


class LockstepClock:
    """Fly one control period step by step; ``poll_peers(timeout_s)`` reads the peers meanwhile."""

    def __init__(self, motion: MotionControl, neighbors: Neighbors, peers: PeerEndpoint, radio: SimulatedRadio,
                 stats: NodeStats, poll_peers: Callable[[float], None], physics_hz: float,
                 beacon_wait_s: float = 1.0) -> None:
        self.motion, self.neighbors, self.peers, self.radio, self.stats = motion, neighbors, peers, radio, stats
        self.poll_peers = poll_peers
        self.physics_hz, self.beacon_wait_s = float(physics_hz), float(beacon_wait_s)
        self.flight_due = False
        self._gone: set[int] = set()  # neighbors given up on this period (a missed beacon)

    def fly_period(self, period: int) -> None:
        """The decided period's flight, one physics step at a time, then the end-of-period sample."""
        self.flight_due = False
        m = self.motion
        d = m.driver
        assert d is not None
        ticks = round(m.spec.control_period_s * self.physics_hz)
        tel = d.telemetry
        self._gone = set()
        try:
            for s in range(ticks):
                if tel is not None and m.separation is not None and not m.spec.hold:
                    self._step_separation(period, period * ticks + s, tel, self._filters())
                tel = d.lockstep_step(1.0 / self.physics_hz)
                self.stats.lockstep_ticks += 1
        except BridgeError as err:  # the vehicle stopped answering: the supervisor decides what follows
            self.stats.failsafe_events.append((time.monotonic(), "lockstep", str(err)))
            tel = d.telemetry
        if tel is None:
            return
        if m.motion_goal is not None and m.motion_goal[0] == "velocity" and m.may_command():
            m.set_goal("position", d.guard.position(tel.position_m))  # a velocity lasts one period
        p, v = np.asarray(tel.position_m, dtype=float), np.asarray(tel.velocity_mps, dtype=float)
        m.register["LUT_L0"].write_many({"round_position_m": p, "round_velocity_mps": v, "round_period": period},
                                        "round")
        self.radio.report_position(p, v, period)

    def _filters(self) -> bool:
        m = self.motion
        return (m.separation is not None and not m.spec.hold and m.motion_goal is not None
                and m.may_command() and m.mission_period >= 0)

    def _step_separation(self, period: int, tick: int, tel: Any, filtering: bool = True) -> None:
        """Step ``tick``: beacon out (always: a holding neighbor still moves), the near free neighbors'
        beacons of this step in, then (``filtering``) the barrier on the command: velocity setpoint
        while it binds, else the goal itself."""
        m = self.motion
        f = m.separation
        assert f is not None and m.driver is not None
        p = np.asarray(tel.position_m, dtype=float)
        distance = {j: float(np.linalg.norm(q - p)) for j, q in self.neighbors.positions(time.monotonic()).items()
                    if f.free[j] and j != m.spec.index}  # to the free neighbors, as last known
        reach = m.beacon_range_m()
        to = [j for j, dist in distance.items() if dist < reach]
        if to:
            payload = np.concatenate([p, tel.velocity_mps, [tick]]).astype(np.float32)
            self.peers.send(period, payload, kind="beacon", to=to)
            self.stats.beacons_sent += 1
        wait_for = {j for j, dist in distance.items() if dist < f.reach_m + ACTIVATION_MARGIN_M and j not in self._gone}
        deadline = time.monotonic() + self.beacon_wait_s
        while missing := {j for j in wait_for if self.neighbors.last_step(j) < tick}:
            if time.monotonic() > deadline:  # (a neighbor that stopped: the mission ended, or it failed)
                self.stats.lockstep_beacon_misses += len(missing)
                self._gone |= missing
                break
            self.poll_peers(0.002)
        if not filtering or m.motion_goal is None:
            return
        neighbors = self.neighbors.at_step(tick, time.monotonic())
        # always filtered (walls too), as the simulation filters every command
        m.stream_barrier(m.barrier_command(p, neighbors, f.near(p, neighbors), 1e-9))
