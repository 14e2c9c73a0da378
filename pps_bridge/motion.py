"""Motion with separation: the decision's motion action turned into what the vehicle is told to fly.

A position target (moved out of the neighbors' balls without the on-board filter, `keep_separation`;
moved to make up for the decision's latency, `LatencyCompensation`) or a velocity for one control
period. While the separation barrier binds (a neighbor near enough that the simulation's filter
changes the command) the filtered velocity command toward that goal is streamed instead, as the
simulation's kinematic backend does every physics step; when it lets go, the goal itself again.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from pps_bridge.motion_driver import MavlinkMotionDriver
from pps_bridge.neighbors import ACTIVATION_MARGIN_M, BEACON_HZ, Neighbors
from pps_bridge.node_stats import NodeStats
from pps_bridge.register import RegisterPlane
from pps_bridge.safety import LatencyCompensation, SeparationFilter, keep_separation
from swarm_env.environment.actions import MOTION_HOVER, MOTION_POSITION, MOTION_VELOCITY

MAX_EXTRAPOLATION_S = 0.1  # wall seconds a telemetry report is moved on by its velocity at most


class MotionControl:
    """The node's motion goal and how it reaches the vehicle (see the module docstring).

    ``may_command()`` says whether the node flies the vehicle now (the supervisor: no failsafe, no
    pilot); ``mission_period`` is the period last decided (-1 before the mission)."""

    def __init__(self, spec: Any, driver: MavlinkMotionDriver | None, neighbors: Neighbors, stats: NodeStats,
                 register: RegisterPlane, may_command: Callable[[], bool], *,
                 separation: SeparationFilter | None = None, compensation: LatencyCompensation | None = None,
                 lockstep: bool = False) -> None:
        self.spec, self.driver, self.neighbors, self.stats, self.register = spec, driver, neighbors, stats, register
        self.may_command = may_command
        self.separation, self.compensation, self.lockstep = separation, compensation, lockstep
        self.time_scale = 1.0
        self.mission_period = -1
        self.motion_goal: tuple[str, np.ndarray] | None = None  # ("position", target) or ("velocity", v)
        self.separating = False  # the filter streams velocity setpoints now
        self.hover_target_m: np.ndarray | None = None
        self.velocity_until_s = math.inf
        self._last_separation_s = -math.inf

    # --- the decision's motion -------------------------------------------------------------------
    def apply(self, action: dict[str, Any], obs: dict[str, Any], period: int) -> None:
        """The motion part of a decided action (the caller checked that the node may command)."""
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
            target = self.hover_target_m if self.spec.hold else self._compensate(keep(self.hover_target_m), obs,
                                                                                   period)
            self.set_goal("position", target)
        elif mode == MOTION_POSITION:
            self.hover_target_m = None
            self.set_goal("position", self._compensate(keep(action["position_m"]), obs, period))
        elif mode == MOTION_VELOCITY:
            # "this velocity for one control period" (the environment's meaning): streamed until the
            # period is over, then the vehicle holds where it is, so a late or lost next decision never
            # lets it run on
            self.hover_target_m = None
            self.set_goal("velocity", action["velocity_mps"])
            if not self.lockstep:  # (in lockstep the period's flight ends it)
                self.velocity_until_s = time.monotonic() + self.spec.control_period_s / self.time_scale
            return
        tel = self.driver.telemetry
        if tel is not None:
            self.stats.telemetry_age_at_setpoint_s.append(time.monotonic() - tel.received_s)

    def end_velocity_period(self) -> None:
        """A velocity action lasts one control period: then hold the position reached."""
        d = self.driver
        if time.monotonic() < self.velocity_until_s or d is None or d.telemetry is None:
            return
        self.velocity_until_s = math.inf
        if self.may_command():
            self.set_goal("position", d.guard.position(d.telemetry.position_m))

    def _compensate(self, target: np.ndarray, obs: dict[str, Any], period: int) -> np.ndarray:
        """The target moved to make up for the decision's latency (`LatencyCompensation`), where the
        decision observed the round's sample and the separation barrier does not bind now (the
        prediction knows no neighbor); else the target itself."""
        c = self.compensation
        if c is None or self.driver is None or self.register["LUT_L0"].get("round_period", default=None) \
                != period - 1:
            return target
        now_motion = self.own_motion()
        if now_motion is None:
            return target
        goal = self.driver.guard.position(target)
        if self.separation is not None:  # the prediction knows no neighbor: not while the barrier binds
            current = self.neighbors.positions(time.monotonic())
            near = self.separation.near(now_motion[0], current, ACTIVATION_MARGIN_M)
            if near:
                command = self.separation.position_command(now_motion[0], goal)
                if not np.allclose(self.separation.filter(now_motion[0], command, {j: current[j] for j in near}),
                                   command, rtol=0.0, atol=1e-6):
                    return target
        l0 = obs["L0_motion"]
        out = c.target(np.asarray(l0["position_m"], dtype=float), np.asarray(l0["velocity_mps"], dtype=float),
                       now_motion[0], now_motion[1], goal)
        if self.stats.rounds and self.stats.rounds[-1]["period"] == period:
            self.stats.rounds[-1]["compensated_target_m"] = out.tolist()
        return out

    def set_goal(self, kind: str, value: Any) -> None:
        """The motion the node wants (the guard's position target or velocity): sent as such, or, while
        the separation filter is active, as the filtered velocity command toward it."""
        self.motion_goal = (kind, np.array(value, dtype=float))
        if self.driver is None:
            return
        if not self.lockstep and self.separation_step(force=True):
            return
        self.send_goal()

    def send_goal(self) -> None:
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

    def beacon_range_m(self) -> float:
        """Neighbors within this distance get beacons: the barrier's reach plus the most two vehicles
        can close in one control period (their positions from the radio are a period old)."""
        assert self.separation is not None
        return (self.separation.reach_m + ACTIVATION_MARGIN_M
                + 2.0 * self.spec.flight.max_speed_mps * self.spec.control_period_s)

    def separation_step(self, force: bool = False, now: float | None = None) -> bool:
        """While the barrier binds: stream the filtered velocity command toward the motion goal (True);
        else (back to) the goal itself, flown by the autopilot's own position loop (False)."""
        f = self.separation
        if f is None or self.driver is None or self.spec.hold or self.motion_goal is None:
            return False
        if not self.may_command() or self.mission_period < 0:
            return False
        now = time.monotonic() if now is None else now
        if not force and now - self._last_separation_s < 0.5 / BEACON_HZ:
            return self.separating
        self._last_separation_s = now
        own = self.own_motion(now)
        if own is None:
            return False
        p, _ = own
        neighbors = self.neighbors.positions(now)
        near = f.near(p, neighbors, ACTIVATION_MARGIN_M)
        return self.stream_barrier(self.barrier_command(p, neighbors, near, 1e-6) if near else None, force)

    def barrier_command(self, p: np.ndarray, neighbors: dict[int, np.ndarray], near: list[int],
                        atol: float) -> np.ndarray | None:
        """The filtered velocity command toward the motion goal where the barrier (against ``near``)
        changes the command by more than ``atol``; else None."""
        f, d = self.separation, self.driver
        assert f is not None and d is not None and self.motion_goal is not None
        kind, value = self.motion_goal
        command = f.position_command(p, d.guard.position(value)) if kind == "position" else d.guard.velocity(value, p)
        filtered = f.filter(p, command, {j: neighbors[j] for j in near})
        return None if np.allclose(filtered, command, rtol=0.0, atol=atol) else filtered

    def stream_barrier(self, safe: np.ndarray | None, force: bool = False) -> bool:
        """The filtered velocity while the barrier binds (True); else (back to) the goal itself."""
        assert self.driver is not None
        if safe is None:
            if self.separating and not force:  # the barrier let go: the goal itself again
                self.send_goal()
            self.separating = False
            return False
        self.separating = True
        self.stats.separation_updates += 1
        self.driver.set_velocity_target(safe)
        return True
