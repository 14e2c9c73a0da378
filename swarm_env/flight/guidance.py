"""The outer position loop shared by both backends: setpoints -> speed-limited velocity command.

Position setpoints (and hold nodes) go through a P controller on position, ``v = K e``, saturated at
``max_speed``. A plain P loop asks for more deceleration than the vehicle has when
``K * max_speed > 2 a_b``; in that case, like ArduPilot's square-root controller, the speed is also
capped on the braking curve ``sqrt(2 a_b |e|)`` so the command can be followed down to the target.
With the defaults (K = 2 /s, max speed 1 m/s, a_b = max_accel / 2 = 1 m/s^2) the braking curve
never binds and is skipped. Velocity setpoints pass through unchanged (already speed-clipped).

The loop runs every physics sub-step, so it is written for small per-call overhead: preallocated
buffers, no Python loop over nodes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from swarm_env.flight.kernels import velocity_command

if TYPE_CHECKING:
    from swarm_env.flight.base import FlightConfig, FlightSetpoints
    from swarm_env.flight.safety import SafetyFilter

DEFAULT_POSITION_GAIN_PER_S = 2.0
BRAKING_FRACTION = 0.5  # braking curve uses this fraction of max_accel, leaving room for tracking lag


class PositionLoop:
    """Velocity command (N, 3) from the current setpoints and positions.

    ``num_nodes`` may be a shape, e.g. (B, N) for a batch of worlds: every array then has those
    leading axes and each element is computed as for one world.

    Per-node scalars (distance, speed scale) are kept replicated over the three axes, so every
    step operation works on same-shape (N, 3) arrays, which numpy runs fastest; velocity rows get
    a zero position gain and their setpoint added, instead of a masked copy.
    """

    def __init__(
        self,
        num_nodes: int | tuple[int, ...],
        gain_per_s: float,
        max_speed_mps: float,
        braking_accel_mps2: float,
    ) -> None:
        self.gain_per_s = float(gain_per_s)
        self.max_speed_mps = float(max_speed_mps)
        self.braking_accel_mps2 = float(braking_accel_mps2)
        self._braking_binds = self.gain_per_s * self.max_speed_mps > 2.0 * self.braking_accel_mps2
        shape = (*np.atleast_1d(num_nodes).astype(int).tolist(), 3)
        # below this distance the P term is under the speed limit: max(d, d_sat) folds the
        # saturation into one division, v = e * v_max / max(d, v_max / K)
        self._saturation_distance = np.full(shape, self.max_speed_mps / self.gain_per_s)
        self.target = np.zeros(shape)  # position targets (rows of velocity nodes unused)
        self._velocity = np.zeros(shape)  # velocity setpoints (zero on position rows)
        self._speed_limit = np.zeros(shape)  # v_max on position rows, 0 on velocity rows
        self._any_velocity = False
        self._error = np.zeros(shape)
        self._braking_num = np.full(shape, 2.0 * self.braking_accel_mps2)
        self.command = np.zeros(shape)

    def set_targets(self, is_position: np.ndarray, value: np.ndarray) -> None:
        """Rows with ``is_position`` are position targets (m); the others velocity setpoints (m/s)."""
        pos_rows = is_position[..., None]
        self.target[:] = np.where(pos_rows, value, 0.0)
        self._velocity[:] = np.where(pos_rows, 0.0, value)
        self._speed_limit[:] = np.where(pos_rows, self.max_speed_mps, 0.0)
        self._any_velocity = bool((~is_position).any())

    def velocity_command(self, positions_m: np.ndarray) -> np.ndarray:
        """The command buffer (N, 3), overwritten on each call; callers may edit it in place."""
        rows = (-1, 3)  # every buffer is C-contiguous: these reshapes are views
        velocity_command(
            self.target.reshape(rows), np.ascontiguousarray(positions_m, dtype=np.float64).reshape(rows),
            self._speed_limit.reshape(rows), self._saturation_distance.reshape(rows), self._braking_num.reshape(rows),
            self._velocity.reshape(rows), self._braking_binds, self._any_velocity, self._error.reshape(rows),
            self.command.reshape(rows))
        return self.command


def position_to_velocity(
    error_m: np.ndarray, gain_per_s: float, max_speed_mps: float, braking_accel_mps2: float
) -> np.ndarray:
    """Stateless form of :class:`PositionLoop` for position errors (N, 3): the commanded velocity."""
    loop = PositionLoop(error_m.shape[0], gain_per_s, max_speed_mps, braking_accel_mps2)
    loop.set_targets(np.ones(error_m.shape[0], dtype=bool), error_m)
    return loop.velocity_command(np.zeros_like(error_m)).copy()


def pinned_targets(
    setpoints: FlightSetpoints, safety: SafetyFilter, config: FlightConfig, home_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The safe (is_position, value) targets both backends follow, with hold and static nodes pinned
    to their initial position whatever was asked."""
    setpoints.check_num_nodes(config.num_nodes)
    is_position, value = safety.sanitize(setpoints)
    fixed = ~config.free
    is_position[fixed] = True
    value[fixed] = home_m[fixed]
    return is_position, value
