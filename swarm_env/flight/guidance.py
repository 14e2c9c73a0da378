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

import numpy as np

from swarm_env.flight.base import row_dot

DEFAULT_POSITION_GAIN_PER_S = 2.0
BRAKING_FRACTION = 0.5  # braking curve uses this fraction of max_accel, leaving room for tracking lag


class PositionLoop:
    """Velocity command (N, 3) from the current setpoints and positions."""

    def __init__(
        self,
        num_nodes: int,
        gain_per_s: float,
        max_speed_mps: float,
        braking_accel_mps2: float,
    ) -> None:
        self.gain_per_s = float(gain_per_s)
        self.max_speed_mps = float(max_speed_mps)
        self.braking_accel_mps2 = float(braking_accel_mps2)
        # below this distance the P term is under the speed limit: max(d, d_sat) folds the
        # saturation into one division, v = e * v_max / max(d, v_max / K)
        self._saturation_distance_m = self.max_speed_mps / self.gain_per_s
        self._braking_binds = self.gain_per_s * self.max_speed_mps > 2.0 * self.braking_accel_mps2
        self.target = np.zeros((num_nodes, 3))
        self._velocity_rows = np.zeros((num_nodes, 3), dtype=bool)
        self._any_velocity = False
        self._error = np.zeros((num_nodes, 3))
        self._dist = np.zeros(num_nodes)
        self._scale = np.zeros(num_nodes)
        self.command = np.zeros((num_nodes, 3))

    def set_targets(self, is_position: np.ndarray, value: np.ndarray) -> None:
        """Rows with ``is_position`` are position targets (m); the others velocity setpoints (m/s)."""
        self.target[:] = value
        self._velocity_rows[:] = ~is_position[:, None]
        self._any_velocity = bool((~is_position).any())

    def velocity_command(self, positions_m: np.ndarray) -> np.ndarray:
        """The command buffer (N, 3), overwritten on each call; callers may edit it in place."""
        err = np.subtract(self.target, positions_m, out=self._error)
        dist = np.sqrt(row_dot(err, err), out=self._dist)
        scale = np.maximum(dist, self._saturation_distance_m, out=self._scale)
        np.divide(self.max_speed_mps, scale, out=scale)  # = min(K, v_max / d)
        if self._braking_binds:
            # |v| <= sqrt(2 a_b d)  <=>  scale <= sqrt(2 a_b / d)
            braking = np.sqrt((2.0 * self.braking_accel_mps2) / np.maximum(dist, 1e-12))
            np.minimum(scale, braking, out=scale)
        command = np.multiply(err, scale[:, None], out=self.command)
        if self._any_velocity:
            np.copyto(command, self.target, where=self._velocity_rows)
        return command


def position_to_velocity(
    error_m: np.ndarray, gain_per_s: float, max_speed_mps: float, braking_accel_mps2: float
) -> np.ndarray:
    """Stateless form of :class:`PositionLoop` for position errors (N, 3): the commanded velocity."""
    loop = PositionLoop(error_m.shape[0], gain_per_s, max_speed_mps, braking_accel_mps2)
    loop.set_targets(np.ones(error_m.shape[0], dtype=bool), error_m)
    return loop.velocity_command(np.zeros_like(error_m)).copy()
