"""Control allocation: collective thrust and body torques <-> four rotor thrusts, with motor dynamics.

Body frame x forward, y left, z up. For rotor i at (x_i, y_i, 0) with thrust f_i along body z and
spin s_i (+1 counter-clockwise seen from above):

    T     = sum f_i
    tau_x = sum  y_i f_i
    tau_y = sum -x_i f_i
    tau_z = sum -s_i (k_m / k_f) f_i     (the air drag on a CCW rotor yaws the body clockwise)

``wrench = A f`` with A the 4x4 matrix of these rows. The mixer inverts A for the demanded wrench,
clips each rotor to [0, T_max], converts to rotor speed ``w = sqrt(f / k_f)``, passes the speed
through a first-order motor lag (exact discretisation), and maps the *achieved* thrusts
``f = k_f w^2`` back through A. The backend applies that wrench to the one rigid body: the net
force ``T`` along body z at the centre of mass and the net torque (tau_x, tau_y, tau_z) — exactly
the resultant of the four rotor forces and drag torques, since the rotor hubs are rigidly attached.

:meth:`RotorMixer.step` is the readable reference; :class:`~swarm_env.flight.pid.CascadedController`
runs the same arithmetic with the inverse allocation folded into its rate-loop matrix (tests check
that the two agree) and keeps the rotor speeds in this object.
"""

from __future__ import annotations

import math

import numpy as np

from swarm_env.flight.quadrotor_params import QuadrotorParams


def allocation_matrix(params: QuadrotorParams) -> np.ndarray:
    pos = params.rotor_positions_m
    spin = np.asarray(params.spin_directions, dtype=float)
    ratio = params.torque_coeff_nm_per_radps2 / params.thrust_coeff_n_per_radps2
    return np.vstack((np.ones(4), pos[:, 1], -pos[:, 0], -spin * ratio))


class RotorMixer:
    """Vectorized over M drones; holds each rotor's speed (the motors' state)."""

    def __init__(self, params: QuadrotorParams, num_drones: int, dt_s: float) -> None:
        self.params = params
        alloc = allocation_matrix(params)
        self.allocation = alloc
        # row-vector forms: f_row = u_row @ inv(A).T ; u_row = f_row @ A.T
        self._inverse_t = np.ascontiguousarray(np.linalg.inv(alloc).T)
        self._forward_t = np.ascontiguousarray(alloc.T)
        self.max_rotor_thrust_n = params.max_rotor_thrust_n
        self._k_f = params.thrust_coeff_n_per_radps2
        self._inv_k_f = 1.0 / self._k_f
        self.motor_lag = 1.0 - math.exp(-dt_s / params.motor_time_constant_s)
        self.rotor_speed_radps = np.zeros((num_drones, 4))
        self._buf = np.empty((num_drones, 4))

    def reset_to_hover(self) -> None:
        hover = math.sqrt(self.params.hover_rotor_thrust_n * self._inv_k_f)
        self.rotor_speed_radps[:] = hover

    def step(self, wrench_cmd: np.ndarray) -> np.ndarray:
        """Demanded (M, 4) [T, tau_x, tau_y, tau_z] -> achieved (M, 4) after saturation and motor lag."""
        f = np.matmul(wrench_cmd, self._inverse_t, out=self._buf)
        np.clip(f, 0.0, self.max_rotor_thrust_n, out=f)
        f *= self._inv_k_f
        np.sqrt(f, out=f)  # commanded rotor speed
        w = self.rotor_speed_radps
        f -= w
        f *= self.motor_lag
        w += f
        np.multiply(w, w, out=f)
        f *= self._k_f  # achieved rotor thrusts
        return f @ self._forward_t

    def rotor_thrusts_n(self) -> np.ndarray:
        return self._k_f * self.rotor_speed_radps**2
