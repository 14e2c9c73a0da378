"""Safety rules applied on the node, before anything leaves it.

* `SetpointGuard`: every setpoint is checked against the geofence (a world-frame box) and the
  speed limit before the motion driver sends it: positions are clipped into the fence, velocities
  are capped in norm and any component pushing out of the fence at its wall is zeroed.
* `Watchdog`: which failsafe applies now: lost vehicle heartbeat, stale telemetry, lost peers or a
  stale solution → hold position; still unresolved after ``land_after_s`` → land (trouble that
  clears for less than ``clear_after_s`` before coming back counts from its first start).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pps_bridge.errors import bridge_error

SAFE_OK, SAFE_HOLD, SAFE_LAND = "ok", "hold", "land"


@dataclass(frozen=True, eq=False)
class SetpointGuard:
    """Geofence box (world frame, metres) and a speed limit (m/s)."""

    fence_min_m: np.ndarray
    fence_max_m: np.ndarray
    max_speed_mps: float

    def __post_init__(self) -> None:
        lo = np.asarray(self.fence_min_m, dtype=float)
        hi = np.asarray(self.fence_max_m, dtype=float)
        if lo.shape != (3,) or hi.shape != (3,) or not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise bridge_error("geofence", (lo.tolist(), hi.tolist()), "two finite 3-vectors (min, max) in metres")
        if not (hi > lo).all():
            raise bridge_error("geofence max", hi.tolist(), f"> min {lo.tolist()} on every axis")
        if not (math.isfinite(self.max_speed_mps) and self.max_speed_mps > 0):
            raise bridge_error("max_speed_mps", self.max_speed_mps, "a finite number > 0")
        object.__setattr__(self, "fence_min_m", lo)
        object.__setattr__(self, "fence_max_m", hi)

    def position(self, target_m: ArrayLike) -> np.ndarray:
        t = np.asarray(target_m, dtype=float)
        if t.shape != (3,) or not np.isfinite(t).all():
            raise bridge_error("position setpoint", t.tolist(), "3 finite numbers (metres, world frame)")
        return np.clip(t, self.fence_min_m, self.fence_max_m)

    def velocity(self, velocity_mps: ArrayLike, position_m: ArrayLike | None = None) -> np.ndarray:
        v = np.asarray(velocity_mps, dtype=float)
        if v.shape != (3,) or not np.isfinite(v).all():
            raise bridge_error("velocity setpoint", v.tolist(), "3 finite numbers (m/s, world frame)")
        norm = float(np.linalg.norm(v))
        if norm > self.max_speed_mps:
            v = v * (self.max_speed_mps / norm)
        if position_m is not None:
            p = np.asarray(position_m, dtype=float)
            v = np.where((p >= self.fence_max_m) & (v > 0), 0.0, v)
            v = np.where((p <= self.fence_min_m) & (v < 0), 0.0, v)
        return v


@dataclass
class Watchdog:
    """Decide ok / hold / land from the ages of the vehicle heartbeat, its telemetry, the peers and the
    solution. A land timer survives short recoveries (< ``clear_after_s``), so a flapping cause
    (a stalling medium, a link that comes and goes) escalates to a landing instead of flapping forever."""

    heartbeat_timeout_s: float = 3.0
    peer_timeout_s: float = 5.0
    solution_timeout_s: float = 3.0
    land_after_s: float = 10.0
    require_peers: bool = True
    telemetry_timeout_s: float = 1.0
    clear_after_s: float = 10.0
    _trouble_since_s: float | None = field(default=None, repr=False)
    _ok_since_s: float | None = field(default=None, repr=False)
    reason: str = ""

    def __post_init__(self) -> None:
        for name in ("heartbeat_timeout_s", "peer_timeout_s", "solution_timeout_s", "land_after_s",
                     "telemetry_timeout_s", "clear_after_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise bridge_error(f"watchdog {name}", value, "a finite number of seconds >= 0")

    def check(self, now_s: float, heartbeat_age_s: float, peer_age_s: float, solution_age_s: float,
              telemetry_age_s: float = 0.0) -> str:
        reasons = []
        if heartbeat_age_s > self.heartbeat_timeout_s:
            reasons.append("vehicle heartbeat lost")
        elif telemetry_age_s > self.telemetry_timeout_s:
            reasons.append("telemetry stale")
        if self.require_peers and peer_age_s > self.peer_timeout_s:
            reasons.append("peers lost")
        if solution_age_s > self.solution_timeout_s:
            reasons.append("solution stale")
        if not reasons:
            if self._ok_since_s is None:
                self._ok_since_s = now_s
            if self._trouble_since_s is not None and now_s - self._ok_since_s >= self.clear_after_s:
                self._trouble_since_s = None
            self.reason = ""
            return SAFE_OK
        self._ok_since_s = None
        self.reason = ", ".join(reasons)
        if self._trouble_since_s is None:
            self._trouble_since_s = now_s
        return SAFE_LAND if now_s - self._trouble_since_s >= self.land_after_s else SAFE_HOLD


def keep_separation(target_m: ArrayLike, neighbors_m: ArrayLike, min_separation_m: float,
                    passes: int = 3) -> np.ndarray:
    """Move a position target out of every neighbor's ``min_separation_m`` ball (world frame).

    Neighbors' positions come from their beacons (LUT_L3). The emulated autopilots, like real ones,
    know nothing of other vehicles, so the node keeps the separation the environment's flight
    safety filter enforces; a target that coincides with a neighbor is pushed along +x.
    """
    t = np.array(target_m, dtype=float)
    nbs = np.asarray(neighbors_m, dtype=float).reshape(-1, 3)
    if min_separation_m <= 0 or nbs.size == 0:
        return t
    for _ in range(passes):
        moved = False
        for nb in nbs:
            d = t - nb
            dist = float(np.linalg.norm(d))
            if dist < min_separation_m:
                direction = d / dist if dist > 1e-9 else np.array([1.0, 0.0, 0.0])
                t = nb + direction * min_separation_m * 1.001
                moved = True
        if not moved:
            break
    return t


class SeparationFilter:
    """The on-board separation filter: the simulation's barrier (`swarm_env.flight.safety.SafetyFilter`)
    applied to this vehicle's commanded velocity, with the neighbors as this node knows them.

    The simulation filters every free node's velocity command with barrier constraints against every
    other node (`SafetyFilter.filter_velocity`): against a free neighbor each of the two takes half of
    the pair barrier (``v_i · n >= -min(k gap / 2, sqrt(a_b gap))``, both brake alike), against an
    obstacle (hold or ground node) the node takes all of it (``min(k gap, sqrt(2 a_b gap))``). A
    node's filtered row depends only on its own command and on the positions, so each node computing
    its own row with the neighbors' positions gets exactly its share of the swarm-wide result: the
    pair's motion is the simulation's. Here the same function runs on a swarm of this node and the
    neighbors it knows (their scenario roles say which are free), with the scenario's room, speed,
    acceleration and separation; there is no second copy of the rule.

    ``position_command`` is the simulation's position loop (`swarm_env.flight.guidance`, the gain and
    braking curve of the kinematic backend): with the filter active the node streams velocity
    setpoints (the filtered command) instead of the position target, as the backend does every
    physics step.
    """

    def __init__(self, index: int, bounds_min_m: ArrayLike, bounds_max_m: ArrayLike, free: ArrayLike,
                 max_speed_mps: float, max_accel_mps2: float, min_separation_m: float) -> None:
        from swarm_env.flight.base import FlightConfig
        from swarm_env.flight.guidance import BRAKING_FRACTION, DEFAULT_POSITION_GAIN_PER_S

        flags = np.asarray(free)
        if flags.ndim != 1 or flags.size == 0 or flags.dtype != bool:
            raise bridge_error("separation free", flags.tolist(), "a 1-D array of bools, one per node of the swarm")
        n = int(flags.size)
        if not (isinstance(index, (int, np.integer)) and 0 <= index < n):
            raise bridge_error("separation index", index, f"an integer in [0, {n - 1}]")
        lo = np.asarray(bounds_min_m, dtype=float)
        hi = np.asarray(bounds_max_m, dtype=float)
        if lo.shape != (3,) or hi.shape != (3,) or not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise bridge_error("separation bounds", (lo.tolist(), hi.tolist()), "two finite 3-vectors (min, max), m")
        if not (hi > lo).all():
            raise bridge_error("separation bounds max", hi.tolist(), f"> min {lo.tolist()} on every axis")
        for name, value in (("max_speed_mps", max_speed_mps), ("max_accel_mps2", max_accel_mps2)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise bridge_error(f"separation {name}", value, "a finite number > 0")
        if not (isinstance(min_separation_m, (int, float)) and math.isfinite(min_separation_m)
                and min_separation_m > 0):
            raise bridge_error("separation min_separation_m", min_separation_m, "a finite number > 0 (m)")
        self.index = int(index)
        self.free = flags.copy()
        self.max_speed_mps = float(max_speed_mps)
        self.gain_per_s = DEFAULT_POSITION_GAIN_PER_S
        self.braking_accel_mps2 = BRAKING_FRACTION * float(max_accel_mps2)
        self._config_args = dict(bounds_min_m=lo, bounds_max_m=hi, max_speed_mps=float(max_speed_mps),
                                 max_accel_mps2=float(max_accel_mps2), min_separation_m=float(min_separation_m))
        self._config_type = FlightConfig
        self._filters: dict[tuple[int, ...], Any] = {}
        # beyond this distance from every neighbor no constraint can bind (the simulation's own reach)
        self.reach_m = float(self._filter_for((self.index,)).pair_reach_m)

    @classmethod
    def for_scenario(cls, scenario: Any, index: int) -> SeparationFilter:
        """The filter of node ``index`` of a `swarm_env` scenario (its room, flight limits and roles)."""
        fl = scenario.flight
        free = np.array([nd.movable for nd in scenario.nodes], dtype=bool)
        return cls(index, scenario.bounds.min_m, scenario.bounds.max_m, free, fl.max_speed_mps,
                   fl.max_accel_mps2, fl.min_separation_m)

    def _filter_for(self, members: tuple[int, ...]) -> Any:
        filt = self._filters.get(members)
        if filt is None:
            from swarm_env.flight.safety import SafetyFilter

            idx = list(members)
            free = self.free[idx]
            config = self._config_type(hold=~free, static=np.zeros(len(idx), dtype=bool), **self._config_args)
            filt = self._filters[members] = SafetyFilter(config)
        return filt

    def position_command(self, position_m: ArrayLike, target_m: ArrayLike) -> np.ndarray:
        """The simulation's position-loop velocity command toward ``target_m`` (m/s, world frame)."""
        from swarm_env.flight.guidance import position_to_velocity

        p = _vector3("separation position_m", position_m)
        t = _vector3("separation target_m", target_m)
        return position_to_velocity((t - p)[None, :], self.gain_per_s, self.max_speed_mps,
                                    self.braking_accel_mps2)[0]

    def near(self, position_m: ArrayLike, neighbors_m: dict[int, ArrayLike], extra_m: float = 0.0) -> list[int]:
        """The neighbors (index order) closer than the barrier's reach (+ ``extra_m``)."""
        p = _vector3("separation position_m", position_m)
        out = []
        for j in sorted(neighbors_m):
            if not (isinstance(j, (int, np.integer)) and 0 <= j < self.free.size) or j == self.index:
                raise bridge_error("separation neighbor index", j,
                                   f"an integer in [0, {self.free.size - 1}] other than {self.index}")
            q = _vector3(f"separation neighbor {j} position_m", neighbors_m[j])
            if float(np.linalg.norm(q - p)) < self.reach_m + extra_m:
                out.append(int(j))
        return out

    def filter(self, position_m: ArrayLike, command_mps: ArrayLike, neighbors_m: dict[int, ArrayLike]) -> np.ndarray:
        """This node's velocity command made safe against ``neighbors_m`` ({index: position}, world
        frame): the row the simulation's swarm-wide filter gives this node for the same positions."""
        p = _vector3("separation position_m", position_m)
        v = _vector3("separation command_mps", command_mps)
        speed = float(np.linalg.norm(v))
        if speed > self.max_speed_mps:  # the simulation's commands are within the speed limit already
            v = v * (self.max_speed_mps / speed)
        near = self.near(p, neighbors_m)
        members = tuple(sorted([self.index, *near]))
        positions = np.array([p if j == self.index else _vector3("", neighbors_m[j]) for j in members])
        velocities = np.zeros_like(positions)
        own = members.index(self.index)
        velocities[own] = v
        filt = self._filter_for(members)
        if not self.free[self.index]:
            return v  # hold and ground nodes are obstacles: never altered
        filt.reset()  # the neighbors' positions are estimates that jump: no pair list carried over
        filt.filter_velocity(positions, velocities)
        return velocities[own].copy()


def _vector3(name: str, value: ArrayLike) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise bridge_error(name, value, "3 finite numbers") from None
    if v.shape != (3,) or not np.isfinite(v).all():
        raise bridge_error(name, v.tolist() if v.ndim else value, "3 finite numbers")
    return v


class LatencyCompensation:
    """Make a late decision land where the simulation's would.

    In the simulation a decision takes no time: the period's flight toward the new target starts at the
    round's sample (position ``p_s``, velocity ``v_s``). On the bridge the vehicle keeps flying its old
    target while the medium closes the period and the policy decides (0.2–0.4 s of flight at
    ``--speed 4``), and is at ``p_a`` (velocity ``v_a``) when the new target arrives. The node predicts
    both flights with the simulation's own flight model (`swarm_env`'s kinematic backend, one vehicle,
    at the environment's physics rate): where the simulation's vehicle ends one control period after
    the sample, and where this one ends one period after the decision, and moves the target by the
    difference (fixed-point rounds) so that the vehicle ends the period where the simulation's
    does. A vehicle at rest on its old target has nothing to make up (``p_a = p_s``): the target is
    unchanged. The separation barrier is not in the prediction (the filter still acts in flight).
    """

    def __init__(self, max_speed_mps: float, max_accel_mps2: float, period_s: float, physics_hz: float = 20.0,
                 rounds: int = 8) -> None:
        for name, value in (("max_speed_mps", max_speed_mps), ("max_accel_mps2", max_accel_mps2),
                            ("period_s", period_s), ("physics_hz", physics_hz)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise bridge_error(f"latency compensation {name}", value, "a finite number > 0")
        if not (isinstance(rounds, int) and rounds >= 1):
            raise bridge_error("latency compensation rounds", rounds, "an integer >= 1")
        from swarm_env.flight import make_flight_backend
        from swarm_env.flight.base import FlightConfig

        self.period_s = float(period_s)
        self.rounds = rounds
        self._backend = make_flight_backend("kinematic", FlightConfig(
            bounds_min_m=np.full(3, -1e6), bounds_max_m=np.full(3, 1e6), hold=np.array([False]),
            static=np.array([False]), max_speed_mps=float(max_speed_mps), max_accel_mps2=float(max_accel_mps2),
            min_separation_m=0.0, physics_hz=float(physics_hz)))

    def predict(self, position_m: ArrayLike, velocity_mps: ArrayLike, target_m: ArrayLike) -> np.ndarray:
        """Where the simulation's vehicle is one period after starting at (position, velocity) toward
        the position target."""
        from swarm_env.flight import FlightSetpoints
        from swarm_env.flight.base import MODE_POSITION

        p = _vector3("latency compensation position_m", position_m)
        v = _vector3("latency compensation velocity_mps", velocity_mps)
        t = _vector3("latency compensation target_m", target_m)
        b = self._backend
        b.reset(p[None, :], np.random.default_rng(0))
        b.set_velocities(v[None, :])  # the flight continues at the velocity it has (reset starts at rest)
        b.apply(FlightSetpoints(mode=np.array([MODE_POSITION]), value=t[None, :]))
        return b.advance(self.period_s).positions_m[0].copy()

    def target(self, sample_position_m: ArrayLike, sample_velocity_mps: ArrayLike, position_m: ArrayLike,
               velocity_mps: ArrayLike, target_m: ArrayLike) -> np.ndarray:
        """The target that takes the vehicle, now at (position, velocity), where the simulation's
        vehicle, at (sample position, sample velocity) when the decision was made, goes toward ``target_m``."""
        t = _vector3("latency compensation target_m", target_m)
        p_s = _vector3("latency compensation sample_position_m", sample_position_m)
        v_s = _vector3("latency compensation sample_velocity_mps", sample_velocity_mps)
        p_a = _vector3("latency compensation position_m", position_m)
        v_a = _vector3("latency compensation velocity_mps", velocity_mps)
        if np.allclose(p_a, p_s, rtol=0.0, atol=1e-6) and np.allclose(v_a, v_s, rtol=0.0, atol=1e-6):
            return t  # nothing happened while the decision was made
        want = self.predict(p_s, v_s, t)
        # fixed point of T -> T + (want - predict(T)), from the simulation's end point (a target far
        # beyond it saturates the speed, where moving the target changes nothing)
        out, best = want.copy(), t
        best_miss = float(np.linalg.norm(want - self.predict(p_a, v_a, t)))
        for _ in range(self.rounds):
            miss = want - self.predict(p_a, v_a, out)
            size = float(np.linalg.norm(miss))
            if size >= best_miss - 1e-4:
                break  # no better: the simulation's end point is out of this vehicle's reach (its accel limit)
            best, best_miss = out, size
            if best_miss < 1e-4:
                break
            out = out + miss
        return best
