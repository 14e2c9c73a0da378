"""Vectorized point-mass flight backend: for large swarms and fast RL.

Every node is a point mass with a speed limit and an acceleration limit, all N integrated at once.
Each physics sub-step (1 / physics_hz):

1. velocity command: position setpoints go through the shared position loop
   (:class:`~swarm_env.flight.guidance.PositionLoop`), velocity setpoints are used as given;
   hold nodes target their initial position;
2. the shared :class:`~swarm_env.flight.safety.SafetyFilter` makes the command safe;
3. the velocity moves toward the command by at most ``max_accel * dt`` (norm), and the position is
   integrated with the trapezoid rule, which is exact for the constant acceleration of the step.

Because the new velocity lies on the segment between the old velocity and the command, both inside
the speed ball, ``|v| <= max_speed`` and ``|dv/dt| <= max_accel`` hold exactly (up to rounding).
Attitude is not modelled: ``attitude_rpy_rad`` is zero. Nothing is random, so trajectories are
bitwise reproducible; ``rng`` is accepted for the protocol.
"""

from __future__ import annotations

import numpy as np

from swarm_env.flight.base import (
    FlightConfig,
    FlightSetpoints,
    FlightState,
    SubstepClock,
    make_state,
)
from swarm_env.flight.guidance import BRAKING_FRACTION, DEFAULT_POSITION_GAIN_PER_S, PositionLoop, pinned_targets
from swarm_env.flight.kernels import trapezoid_step
from swarm_env.flight.safety import DEFAULT_WALL_MARGIN_M, SafetyFilter


class KinematicBackend:
    """Point-mass swarm with speed and acceleration limits; see the module docstring."""

    def __init__(
        self,
        config: FlightConfig,
        position_gain_per_s: float = DEFAULT_POSITION_GAIN_PER_S,
        wall_margin_m: float = DEFAULT_WALL_MARGIN_M,
    ) -> None:
        self.config = config
        self.position_gain_per_s = float(position_gain_per_s)
        self.safety = SafetyFilter(config, wall_margin_m=wall_margin_m)
        self._clock = SubstepClock(config.physics_hz)
        n = config.num_nodes
        self._positions = np.zeros((n, 3))
        self._velocities = np.zeros((n, 3))
        self._home = np.zeros((n, 3))
        self.position_loop = PositionLoop(
            n, self.position_gain_per_s, config.max_speed_mps, BRAKING_FRACTION * config.max_accel_mps2
        )
        # static (and hold) rows target their own initial position, so their command is exactly
        # zero and they never move; the safety filter leaves them alone as obstacles
        self._max_dv = config.max_accel_mps2 * config.physics_dt_s
        self._v_new = np.zeros((n, 3))
        self._ready = False

    def reset(self, initial_positions_m: np.ndarray, rng: np.random.Generator) -> FlightState:
        positions = self.config.validate_initial_positions(initial_positions_m)
        self._positions[:] = positions
        self._velocities[:] = 0.0
        self._home[:] = positions
        self.position_loop.set_targets(np.ones(len(positions), dtype=bool), positions)
        self._clock.reset()
        self.safety.reset()
        self._ready = True
        return self.state()

    def set_velocities(self, velocities_mps: np.ndarray) -> None:
        """Continue from these velocities (``reset`` starts at rest): predictions of a flight in progress."""
        self._require_reset()
        v = np.asarray(velocities_mps, dtype=float)
        if v.shape != self._velocities.shape or not np.isfinite(v).all():
            raise ValueError(f"velocities_mps: got shape {v.shape}; allowed: {self._velocities.shape}, finite (m/s)")
        self._velocities[:] = v

    def apply(self, setpoints: FlightSetpoints) -> None:
        self._require_reset()
        self.position_loop.set_targets(*pinned_targets(setpoints, self.safety, self.config, self._home))

    def advance(self, dt_s: float) -> FlightState:
        self._require_reset()
        for _ in range(self._clock.steps_for(dt_s)):
            self._substep()
        return self.state()

    def state(self) -> FlightState:
        self._require_reset()
        n = self.config.num_nodes
        return make_state(self._positions, self._velocities, np.zeros((n, 3)), self._clock.time_s)

    def close(self) -> None:
        self._ready = False

    # -- internals -------------------------------------------------------------------------------
    def _require_reset(self) -> None:
        if not self._ready:
            raise RuntimeError("KinematicBackend: call reset() first (or the backend was closed)")

    def _substep(self) -> None:
        p = self._positions
        v = self._velocities
        command = self.position_loop.velocity_command(p)
        self.safety.filter_velocity(p, command)
        # |dv| <= max_accel dt, then the trapezoid (exact for the constant acceleration of the step)
        trapezoid_step(p, v, command, self._max_dv, 0.5 * self.config.physics_dt_s, self._v_new)
        v_new = self._v_new
        self._velocities, self._v_new = v_new, v
