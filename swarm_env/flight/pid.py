"""PX4-like cascaded multicopter controller, vectorized over M drones in numpy.

Loops, outermost first (the position P loop is :mod:`swarm_env.flight.guidance`, shared with the
kinematic backend; the safety filter sits between it and this module). All of them run every
physics step (240 Hz):

1. velocity PID (world frame) -> acceleration setpoint ``a = Kp e + Ki I - Kd dv/dt``. The D term
   acts on the measured velocity (derivative on measurement: a setpoint step gives no kick).
   Anti-windup as in PX4's position controller: the integrator is fed
   ``e - (2 / Kp) (a_unlimited - a_limited)`` (tracking anti-windup), and it is also clamped.
2. limits: horizontal ``|a_xy| <= max_accel``, vertical ``-min(max_accel, 0.8 g) <= a_z <= max_accel``,
   tilt ``<= max_tilt`` (checked only when the other two limits allow more tilt) -> thrust vector
   ``F = m (a + g z)``.
3. attitude setpoint = body z along F, heading held at yaw 0; collective thrust = F projected on
   the *current* body z, as PX4 does.
4. attitude P, PX4-style reduced attitude plus yaw: with ``b = R^T F / |F|`` (desired thrust axis in
   the body frame) the tilt error is ``z x b = (-b_y, b_x, 0)`` (axis times sine of the tilt
   error, exact at any tilt), and the yaw error is ``(R_10 - R_01) / 2`` (sine of the heading error
   for a level body) -> body-rate setpoint, limited.
5. body-rate PID (D on measurement, integrator clamped) -> angular acceleration -> torque ``J alpha``.
6. mixer (:mod:`swarm_env.flight.mixer`): wrench -> four rotor thrusts, clipped to [0, T_max],
   rotor speeds ``w = sqrt(T / k_f)`` through a first-order motor lag, achieved thrusts ``k_f w^2``
   -> achieved net force (along body z) and torque on the body.

Why the code looks the way it does: at 8 drones a whole 240 Hz step must stay near 100 us, and a
numpy call on a tiny array costs about a microsecond whatever its size, so the number of calls is
what counts. The loops' linear parts are folded into constant matrices applied to one stacked
buffer: the velocity PID (with gravity through a constant column) is one matrix product, the rate
PID together with the mixer's inverse allocation and the motor-lag factor is another, the attitude P
a third, rotation from quaternion one product of the quaternion outer product. Every array is
preallocated and written with ``out=``; the buffers that hold the previous step for the D terms
are swapped, not copied. ``tests/flight/test_flight_pid.py`` checks the folded arithmetic against a
plain step-by-step reading of the cascade.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm_env.flight.base import GRAVITY_MPS2, row_dot
from swarm_env.flight.mixer import RotorMixer
from swarm_env.flight.quadrotor_params import QuadrotorParams

# R (row-major, 9) as a linear map of the quaternion outer product q q^T (16), q = (x, y, z, w):
# valid for unit quaternions; one product and one matmul per step.
_QUAT_TO_ROT = np.zeros((16, 9))
_QX, _QY, _QZ, _QW = range(4)
for _r, _terms in enumerate(
    (
        ((1, _QW, _QW), (1, _QX, _QX), (-1, _QY, _QY), (-1, _QZ, _QZ)),
        ((2, _QX, _QY), (-2, _QW, _QZ)),
        ((2, _QX, _QZ), (2, _QW, _QY)),
        ((2, _QX, _QY), (2, _QW, _QZ)),
        ((1, _QW, _QW), (-1, _QX, _QX), (1, _QY, _QY), (-1, _QZ, _QZ)),
        ((2, _QY, _QZ), (-2, _QW, _QX)),
        ((2, _QX, _QZ), (-2, _QW, _QY)),
        ((2, _QY, _QZ), (2, _QW, _QX)),
        ((1, _QW, _QW), (-1, _QX, _QX), (-1, _QY, _QY), (1, _QZ, _QZ)),
    )
):
    for _coef, _a, _b in _terms:
        _QUAT_TO_ROT[4 * _a + _b, _r] += _coef


def rotation_matrices(quat_xyzw: np.ndarray) -> np.ndarray:
    """(M, 4) unit quaternions (x, y, z, w) -> (M, 3, 3) body-to-world rotation matrices."""
    outer = quat_xyzw[:, :, None] * quat_xyzw[:, None, :]
    return (outer.reshape(-1, 16) @ _QUAT_TO_ROT).reshape(-1, 3, 3)


@dataclass(frozen=True)
class ControllerGains:
    """Gains per axis (x, y, z) in SI; tuned for the URDF in ``assets`` (tests state the response)."""

    velocity_p_per_s: tuple[float, float, float] = (6.0, 6.0, 6.0)
    velocity_i_per_s2: tuple[float, float, float] = (1.0, 1.0, 1.0)
    velocity_d: tuple[float, float, float] = (0.3, 0.3, 0.1)
    velocity_integrator_limit_mps2: float = 2.0
    attitude_p_per_s: tuple[float, float, float] = (7.0, 7.0, 3.0)
    max_rate_radps: tuple[float, float, float] = (3.8, 3.8, 1.6)  # ~220 deg/s, ~90 deg/s (PX4 defaults)
    rate_p_per_s: tuple[float, float, float] = (22.0, 22.0, 10.0)
    rate_i_per_s2: tuple[float, float, float] = (8.0, 8.0, 4.0)
    rate_d: tuple[float, float, float] = (0.5, 0.5, 0.0)
    rate_integrator_limit_radps2: float = 10.0
    max_tilt_rad: float = math.radians(35.0)
    max_descent_accel_fraction_of_g: float = 0.8  # never ask for less than 20 % of hover thrust


# columns of the stacked loop buffer (M, 23)
_E_VEL = slice(0, 3)  # velocity error, world
_E_VEL_AW = slice(3, 6)  # velocity error after anti-windup (what the velocity integrator sums)
_E_RATE = slice(6, 9)  # body-rate error
_ERRORS_INTEGRATED = slice(3, 9)
_I_VEL = slice(9, 12)  # sums of errors (dt is folded into the I gains)
_I_RATE = slice(12, 15)
_INTEGRALS = slice(9, 15)
_D_VEL = slice(15, 18)  # v - v_prev (1/dt folded into the D gains)
_D_RATE = slice(18, 21)  # w - w_prev
_THRUST = 21  # collective thrust command
_ONE = 22  # constant 1: carries m g into the velocity loop's product
_LOOP_COLUMNS = 23


class CascadedController:
    """Velocity setpoint (world) -> achieved body wrench, for M drones at once."""

    def __init__(
        self,
        params: QuadrotorParams,
        num_drones: int,
        dt_s: float,
        max_accel_mps2: float,
        gains: ControllerGains | None = None,
    ) -> None:
        g = gains or ControllerGains()
        self.params = params
        self.gains = g
        self.dt_s = dt = float(dt_s)
        m = num_drones
        mass = params.mass_kg
        inertia = np.asarray(params.inertia_kgm2, dtype=float)
        self.mixer = RotorMixer(params, m, dt)
        k_f = params.thrust_coeff_n_per_radps2
        lag = self.mixer.motor_lag

        vel_p = np.asarray(g.velocity_p_per_s, dtype=float)
        vel_i = np.asarray(g.velocity_i_per_s2, dtype=float)
        vel_d = np.asarray(g.velocity_d, dtype=float)
        rate_p = np.asarray(g.rate_p_per_s, dtype=float)
        rate_i = np.asarray(g.rate_i_per_s2, dtype=float)
        rate_d = np.asarray(g.rate_d, dtype=float)

        # force setpoint m (a + g z), unlimited: m (Kp e + Ki dt sum(e) - Kd (v - v_prev) / dt) + m g z
        gv = np.zeros((_LOOP_COLUMNS, 3))
        gv[_E_VEL] = np.diag(mass * vel_p)
        gv[_I_VEL] = np.diag(mass * vel_i * dt)
        gv[_D_VEL] = np.diag(-mass * vel_d / dt)
        gv[_ONE, 2] = mass * GRAVITY_MPS2
        self._velocity_gain = gv
        # lag^2 x squared rotor-speed command: inv(A) [T, J (Kp e + Ki dt sum(e) - Kd dw / dt)] / k_f
        inv_alloc_t = np.linalg.inv(self.mixer.allocation).T  # rows: T, tau_x, tau_y, tau_z
        scale = lag * lag / k_f
        gw = np.zeros((_LOOP_COLUMNS, 4))
        gw[_THRUST] = scale * inv_alloc_t[0]
        gw[_E_RATE] = scale * np.diag(inertia * rate_p) @ inv_alloc_t[1:4]
        gw[_I_RATE] = scale * np.diag(inertia * rate_i * dt) @ inv_alloc_t[1:4]
        gw[_D_RATE] = scale * np.diag(-inertia * rate_d / dt) @ inv_alloc_t[1:4]
        self._rotor_gain = gw
        # attitude P on [R (9, row-major), b (3)]: rate = (-K b_y, K b_x, -K_yaw (R_10 - R_01) / 2)
        k_att = np.asarray(g.attitude_p_per_s, dtype=float)
        ga = np.zeros((12, 3))
        ga[10, 0] = -k_att[0]
        ga[9, 1] = k_att[1]
        ga[3, 2] = -0.5 * k_att[2]
        ga[1, 2] = 0.5 * k_att[2]
        self._attitude_gain = ga
        # achieved wrench in the body frame from squared rotor speeds: [0, 0, T, tau_x, tau_y, tau_z]
        alloc = self.mixer.allocation
        out = np.zeros((4, 6))
        out[:, 2] = k_f * alloc[0]
        out[:, 3:6] = k_f * alloc[1:4].T
        self._output_map = out

        self.max_accel_mps2 = float(max_accel_mps2)
        max_descent = min(self.max_accel_mps2, g.max_descent_accel_fraction_of_g * GRAVITY_MPS2)
        self._tan_tilt = math.tan(g.max_tilt_rad)
        # the tilt limit can only bind if the largest horizontal force beats the smallest vertical
        self.tilt_limit_can_bind = self.max_accel_mps2 > (GRAVITY_MPS2 - max_descent) * self._tan_tilt

        # Constants are stored at the full (M, k) shape of the arrays they meet: numpy's
        # same-shape contiguous loops are several times faster than broadcasting on tiny arrays.
        def full(row: np.ndarray | list[float] | float, k: int) -> np.ndarray:
            return np.ascontiguousarray(np.broadcast_to(np.asarray(row, dtype=float), (m, k)))

        inf = math.inf
        self._amax_sq = full((mass * self.max_accel_mps2) ** 2, 3)
        # (F * F) @ _horizontal = |F_xy|^2 in columns x, y and 0 in z (so z keeps a scale of 1)
        self._horizontal = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
        self._sum_rows = np.ones((3, 3))
        self._ones3 = full(1.0, 3)
        self._f_min = full([-inf, -inf, mass * (GRAVITY_MPS2 - max_descent)], 3)
        self._f_max = full([inf, inf, mass * (GRAVITY_MPS2 + self.max_accel_mps2)], 3)
        self._aw_coef = full((2.0 / vel_p) / mass, 3)
        limit = np.concatenate(
            (
                g.velocity_integrator_limit_mps2 / np.maximum(vel_i * dt, 1e-12),
                g.rate_integrator_limit_radps2 / np.maximum(rate_i * dt, 1e-12),
            )
        )
        self._integral_limit = full(limit, 6)
        self._neg_integral_limit = full(-limit, 6)
        self._max_rate = full(g.max_rate_radps, 3)
        self._neg_max_rate = full(-np.asarray(g.max_rate_radps), 3)
        self._zeros4 = full(0.0, 4)
        self._rotor_cmd_max = full(lag * lag * params.max_rotor_speed_radps**2, 4)
        self._keep = full(1.0 - lag, 4)

        # state and scratch, all preallocated
        self._loop = np.zeros((m, _LOOP_COLUMNS))
        self._loop[:, _ONE] = 1.0
        self._views = [self._make_views(m) for _ in range(2)]  # double buffers: now / previous step
        self._parity = 0
        self._qq = np.zeros((m, 4, 4))
        self._qq16 = self._qq.reshape(m, 16)
        self._att_in = np.zeros((m, 12))  # [R (9), b (3)]
        self._rot9 = self._att_in[:, 0:9]
        self._rot = self._rot9.reshape(m, 3, 3)
        self._b = self._att_in[:, 9:12]
        self._acc = np.zeros((m, 3))
        self._acc_limited = np.zeros((m, 3))
        self._sq = np.zeros((m, 3))
        self._scale = np.zeros((m, 3))
        self._force = np.zeros((m, 3))
        self._inv_r = np.zeros((m, 3))
        self._aw = np.zeros((m, 3))
        self._rate_sp = np.zeros((m, 3))
        self._rotor_cmd = np.zeros((m, 4))
        self._rotor_sq = np.zeros((m, 4))
        self._wrench = np.zeros((m, 6))
        loop = self._loop
        self._l_e_vel = loop[:, _E_VEL]
        self._l_e_aw = loop[:, _E_VEL_AW]
        self._l_e_rate = loop[:, _E_RATE]
        self._l_errors = loop[:, _ERRORS_INTEGRATED]
        self._l_integrals = loop[:, _INTEGRALS]
        self._l_d_vel = loop[:, _D_VEL]
        self._l_d_rate = loop[:, _D_RATE]
        self._l_thrust = loop[:, _THRUST]

    @staticmethod
    def _make_views(m: int) -> tuple[np.ndarray, ...]:
        # world rows [F, v, w] and their body-frame images [F_b, v_b, w_b]
        world = np.zeros((m, 3, 3))
        body = np.zeros((m, 3, 3))
        return (
            world,
            body,
            world[:, 1:3].reshape(m, 6),  # [v, w] (filled from PyBullet's state)
            world[:, 0],  # F
            world[:, 1],  # v
            body[:, 0],  # F_b
            body[:, 0, 2],  # F_b,z = collective thrust
            body[:, 2],  # w_b
        )

    def reset(self) -> None:
        """Zero the loop state, motors at hover speed (drones placed at rest)."""
        self._loop[:] = 0.0
        self._loop[:, _ONE] = 1.0
        for views in self._views:
            views[0][:] = 0.0
            views[1][:] = 0.0
        self.mixer.reset_to_hover()

    @property
    def velocity_integral(self) -> np.ndarray:
        """Integral of the (anti-windup) velocity error, m (dt folded back in)."""
        return self._loop[:, _I_VEL] * self.dt_s

    @property
    def rate_integral(self) -> np.ndarray:
        return self._loop[:, _I_RATE] * self.dt_s

    @property
    def rate_setpoint_radps(self) -> np.ndarray:
        return self._rate_sp

    @property
    def thrust_vector_n(self) -> np.ndarray:
        """Desired thrust vector F (world) of the last step, after the limits."""
        return self._force

    def update(self, state_rows: np.ndarray, velocity_sp: np.ndarray) -> np.ndarray:
        """One control step for the physics step that follows.

        ``state_rows`` (M, 13): position, quaternion (x, y, z, w), linear velocity, angular velocity,
        world frame, as PyBullet reports them; ``velocity_sp`` (M, 3) world frame. Returns the
        achieved wrench (M, 6) = [force (3), torque (3)] in the body frame (a buffer reused on the
        next call).
        """
        now = self._views[self._parity]
        before = self._views[1 - self._parity]
        self._parity = 1 - self._parity
        world, body, world_vw, world_f, vel, force_b, thrust_b, rate_b = now
        loop = self._loop

        # rotation matrix from the quaternion, straight into the attitude input
        q = state_rows[:, 3:7]
        np.multiply(q[:, :, None], q[:, None, :], out=self._qq)
        np.matmul(self._qq16, _QUAT_TO_ROT, out=self._rot9)
        np.copyto(world_vw, state_rows[:, 7:13])
        np.subtract(vel, before[4], out=self._l_d_vel)

        # 1. velocity PID -> unlimited force setpoint (gravity included)
        np.subtract(velocity_sp, vel, out=self._l_e_vel)
        acc = np.dot(loop, self._velocity_gain, out=self._acc)

        # 2. limits -> thrust vector F: |F_xy| <= m a_max (scale replicated over the axes),
        # m (g - a_descent) <= F_z <= m (g + a_max)
        scale = self._scale
        np.dot(np.multiply(acc, acc, out=self._sq), self._horizontal, out=scale)
        np.maximum(scale, self._amax_sq, out=scale)
        np.divide(self._amax_sq, scale, out=scale)
        np.sqrt(scale, out=scale)  # [s, s, 1] with s = min(1, m a_max / |F_xy|)
        limited = np.maximum(acc, self._f_min, out=self._acc_limited)
        np.minimum(limited, self._f_max, out=limited)
        force = np.multiply(limited, scale, out=self._force)
        if self.tilt_limit_can_bind:
            h_norm = np.sqrt(row_dot(force[:, 0:2], force[:, 0:2]))
            force[:, 0:2] *= np.minimum(1.0, force[:, 2] * self._tan_tilt / np.maximum(h_norm, 1e-12))[:, None]
        np.copyto(world_f, force)
        # tracking anti-windup: the integrator sums e - (2/Kp) (a_unlimited - a_limited)
        aw = np.subtract(acc, force, out=self._aw)
        aw *= self._aw_coef
        np.subtract(self._l_e_vel, aw, out=self._l_e_aw)

        # 3.-4. F, v and w in the body frame in one product: row x @ R = (R^T x)^T
        np.matmul(world, self._rot, out=body)
        np.copyto(self._l_thrust, thrust_b)
        inv_r = self._inv_r
        np.dot(np.multiply(force, force, out=self._sq), self._sum_rows, out=inv_r)
        np.sqrt(inv_r, out=inv_r)
        np.divide(self._ones3, inv_r, out=inv_r)  # 1 / |F| in every column
        np.multiply(force_b, inv_r, out=self._b)
        rate_sp = np.dot(self._att_in, self._attitude_gain, out=self._rate_sp)
        np.minimum(rate_sp, self._max_rate, out=rate_sp)
        np.maximum(rate_sp, self._neg_max_rate, out=rate_sp)

        # 5. body-rate errors; integrators of both loops (the velocity loop used last step's sum)
        np.subtract(rate_sp, rate_b, out=self._l_e_rate)
        np.subtract(rate_b, before[7], out=self._l_d_rate)
        integrals = self._l_integrals
        integrals += self._l_errors
        np.minimum(integrals, self._integral_limit, out=integrals)
        np.maximum(integrals, self._neg_integral_limit, out=integrals)

        # 6. rate PID, inverse allocation and motor lag in one product: lag * commanded rotor speed
        cmd = np.dot(loop, self._rotor_gain, out=self._rotor_cmd)
        np.maximum(cmd, self._zeros4, out=cmd)
        np.minimum(cmd, self._rotor_cmd_max, out=cmd)  # = each rotor's thrust clipped to [0, T_max]
        np.sqrt(cmd, out=cmd)
        speed = self.mixer.rotor_speed_radps
        speed *= self._keep  # w <- (1 - lag) w + lag w_cmd: exact for a command held over dt
        speed += cmd
        np.multiply(speed, speed, out=self._rotor_sq)
        return np.dot(self._rotor_sq, self._output_map, out=self._wrench)
