"""What a node knows of the other vehicles' motion: their position beacons and the radio's neighbor table.

Beacons (position, velocity[, lockstep step]) go peer to peer to the neighbors near enough for the
separation filter; in lockstep each beacon carries the physics step it was sent at, so a node filters
its command with every neighbor's position of that very step.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pps_bridge.peer import PeerEndpoint

BEACON_HZ = 50.0  # position beacons to the neighbors near enough for the separation filter (wall Hz, at most)
MAX_BEACON_EXTRAPOLATION_S = 0.25  # wall seconds a neighbor's beacon is moved on by its velocity at most
LOCKSTEP_STEPS_KEPT = 64  # lockstep beacons kept per neighbor (one not waiting for us runs < a period ahead)
ACTIVATION_MARGIN_M = 0.25  # the filter takes over within the barrier's reach + this (estimates are not exact)


class Neighbors:
    """The neighbors' last known motion, from beacons (fresh) or radio measurements (a period old)."""

    def __init__(self, index: int, num_nodes: int, lockstep: bool = False) -> None:
        self.index, self.num_nodes, self.lockstep = index, num_nodes, lockstep
        self.time_scale = 1.0  # vehicle seconds per wall second
        # index -> (position, velocity, wall time it held)
        self.state: dict[int, tuple[np.ndarray, np.ndarray, float]] = {}
        # neighbor -> {step: position}: a neighbor may already be a step ahead when its beacons are read
        self.lockstep_positions: dict[int, dict[int, np.ndarray]] = {}
        self._last_beacon_s = -math.inf

    def on_beacon(self, sender: int, values: np.ndarray, now: float) -> bool:
        """Take a beacon's (position, velocity[, step]); False for a malformed one."""
        if values.shape not in ((6,), (7,)):
            return False
        self.state[sender] = (values[:3].astype(float), values[3:6].astype(float), now)
        if values.shape == (7,):
            step = int(values[6])
            held = self.lockstep_positions.setdefault(sender, {})
            held[step] = values[:3].astype(float)
            for old in [k for k in held if k < step - LOCKSTEP_STEPS_KEPT]:
                del held[old]
        return True

    def positions(self, now: float) -> dict[int, np.ndarray]:
        """Every other node's position as known now: its latest beacon moved on by the beacon's
        velocity (as sent, in lockstep), or the position in the last radio measurement."""
        out = {}
        for j, (p, v, t) in self.state.items():
            age_s = 0.0 if self.lockstep else min(max(now - t, 0.0), MAX_BEACON_EXTRAPOLATION_S)
            out[j] = p + v * (age_s * self.time_scale)
        return out

    def at_step(self, tick: int, now: float) -> dict[int, np.ndarray]:
        """The positions, each neighbor where its beacons put it at lockstep step ``tick``."""
        out = self.positions(now)
        for j, held in self.lockstep_positions.items():
            at = max((k for k in held if k <= tick), default=None)
            if at is not None and j in out:
                out[j] = held[at]
        return out

    def last_step(self, j: int) -> int:
        return max(self.lockstep_positions.get(j, {}), default=-1)

    def learn_from_measurement(self, network: dict[str, Any], now: float) -> None:
        """Neighbor positions from the radio measurement (kept where a beacon is fresher)."""
        ids = np.asarray(network["neighbor_id"], dtype=np.int64).ravel()
        pos = np.asarray(network["neighbor_position_m"], dtype=float).reshape(-1, 3)
        heard = np.asarray(network["neighbor_in_range"], dtype=bool).ravel()  # others' positions read zero
        for j, p, ok in zip(ids, pos, heard, strict=True):
            j = int(j)
            if not ok or j == self.index or not 0 <= j < self.num_nodes or not np.isfinite(p).all():
                continue
            old = self.state.get(j)
            if old is None or now - old[2] > 2.0 / BEACON_HZ:
                self.state[j] = (p.copy(), np.zeros(3), now)

    def send_beacon(self, peers: PeerEndpoint, period: int, position_m: np.ndarray, velocity_mps: np.ndarray,
                    reach_m: float, now: float) -> bool:
        """A beacon (rate-limited to `BEACON_HZ`) to the neighbors within ``reach_m``; True if one went."""
        if now - self._last_beacon_s < 1.0 / BEACON_HZ:
            return False
        self._last_beacon_s = now
        to = [j for j, q in self.positions(now).items() if float(np.linalg.norm(q - position_m)) < reach_m]
        if to:
            peers.send(period, np.concatenate([position_m, velocity_mps]).astype(np.float32), kind="beacon", to=to)
        return bool(to)
