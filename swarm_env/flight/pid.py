"""PX4-like cascaded multicopter controller, vectorized over M drones in numpy.

Loops, outermost first (the position P loop is :mod:`swarm_env.flight.guidance`, shared with the
kinematic backend; the safety filter sits between it and this module). All of them run every
physics step (240 Hz):

1. velocity PID (world frame) -> acceleration setpoint ``a = Kp e + Ki I - Kd dv/dt``. The D term
   acts on the measured velocity (derivative on measurement: a setpoint step gives no kick).
   Anti-windup as in PX4's position controller: the integrator is fed
   ``e - (2 / Kp) (a_unlimited - a_limited)`` (tracking anti-windup), and it is also clamped.
2. limits: horizontal ``|a_xy| <= max_accel``, vertical ``-min(max_accel, 0.8 g) <= a_z <= max_accel``,
   tilt ``<= max_tilt`` -> thrust vector ``F = m (a + g z)``.
3. desired attitude: body z along F, heading held at yaw 0 (body x toward world x); collective
   thrust = F projected on the *current* body z (as PX4 does).
4. attitude P on the SO(3) error ``e_R = vee(R_d^T R - R^T R_d) / 2`` -> body-rate setpoint, limited.
5. body-rate PID (D on measurement, integrator clamped) -> angular acceleration -> torque ``J alpha``.
6. mixer (:mod:`swarm_env.flight.mixer`): wrench -> four rotor thrusts, clipped to [0, T_max],
   rotor speeds ``w = sqrt(T / k_f)`` through a first-order motor lag, achieved thrusts ``k_f w^2``
   -> achieved net force (along body z) and torque, plus linear rotor drag.

Why it looks the way it does: at 8 drones one 240 Hz step must cost well under 100 us, and a numpy
call on a tiny array costs about 1 us whatever its size, so the number of calls is what counts.
The loops' linear parts are therefore folded into constant matrices applied to one stacked buffer
(the velocity PID is one matrix product, the rate PID together with the mixer's inverse allocation
is another, rotation from quaternion is one product of the quaternion outer product), every array
is preallocated and written with ``out=``, and no call allocates on the step path. The maths is
the plain cascade above; ``tests/flight`` check it against a straightforward reading.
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
    velocity_i_per_s2: tuple[float, float, float] = (2.0, 2.0, 2.0)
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


# column layout of the stacked loop buffer
_E_VEL = slice(0, 3)  # velocity error, world
_E_VEL_AW = slice(3, 6)  # velocity error after anti-windup (what the integrator integrates)
_E_RATE = slice(6, 9)  # body-rate error
_ERRORS_INTEGRATED = slice(3, 9)
_I_VEL = slice(9, 12)
_I_RATE = slice(12, 15)
_INTEGRALS = slice(9, 15)
_D_VEL = slice(15, 18)  # v - v_prev (1/dt folded into the gains)
_D_RATE = slice(18, 21)  # w - w_prev
_DIFFERENCES = slice(15, 21)
_THRUST = 21
_LOOP_COLUMNS = 22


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
        self.dt_s = float(dt_s)
        m = num_drones
        mass = params.mass_kg
        inertia = np.asarray(params.inertia_kgm2, dtype=float)
        self.mixer = RotorMixer(params, m, dt_s)
        k_f = params.thrust_coeff_n_per_radps2

        vel_p = np.asarray(g.velocity_p_per_s, dtype=float)
        vel_i = np.asarray(g.velocity_i_per_s2, dtype=float)
        vel_d = np.asarray(g.velocity_d, dtype=float)
        rate_p = np.asarray(g.rate_p_per_s, dtype=float)
        rate_i = np.asarray(g.rate_i_per_s2, dtype=float)
        rate_d = np.asarray(g.rate_d, dtype=float)

        # mass-scaled acceleration (= force) from the stacked buffer: m (Kp e + Ki I - Kd dv/dt)
        gv = np.zeros((_LOOP_COLUMNS, 3))
        gv[_E_VEL] = np.diag(mass * vel_p)
        gv[_I_VEL] = np.diag(mass * vel_i)
        gv[_D_VEL] = np.diag(-mass * vel_d / dt_s)
        self._velocity_gain = gv
        # squared rotor-speed command: inv(A) [T, J (Kp e + Ki I - Kd dw/dt)] / k_f
        inv_alloc_t = np.linalg.inv(self.mixer.allocation).T  # rows: T, tau_x, tau_y, tau_z
        gw = np.zeros((_LOOP_COLUMNS, 4))
        gw[_THRUST] = inv_alloc_t[0] / k_f
        gw[_E_RATE] = np.diag(inertia * rate_p) @ inv_alloc_t[1:4] / k_f
        gw[_I_RATE] = np.diag(inertia * rate_i) @ inv_alloc_t[1:4] / k_f
        gw[_D_RATE] = np.diag(-inertia * rate_d / dt_s) @ inv_alloc_t[1:4] / k_f
        self._rotor_gain = gw
        # attitude P: rate_sp = -Kp_att vee(E - E^T) / 2 read off the flattened E = R_d^T R
        katt = np.asarray(g.attitude_p_per_s, dtype=float)
        vk = np.zeros((9, 3))
        for axis, (plus, minus) in enumerate(((7, 5), (2, 6), (3, 1))):
            vk[plus, axis] = -0.5 * katt[axis]
            vk[minus, axis] = 0.5 * katt[axis]
        self._attitude_gain = vk
        # achieved wrench from [w^2 (4), v_body (3)]: [F_body (3), tau_body (3)]
        alloc = self.mixer.allocation
        out = np.zeros((7, 6))
        out[0:4, 2] = k_f * alloc[0]
        out[0:4, 3:6] = k_f * alloc[1:4].T
        out[4:7, 0:3] = -params.linear_drag_n_per_mps * np.eye(3)
        self._output_map = out

        self.max_accel_mps2 = float(max_accel_mps2)
        max_descent = min(self.max_accel_mps2, g.max_descent_accel_fraction_of_g * GRAVITY_MPS2)
        self._m_amax = mass * self.max_accel_mps2
        self._m_descent = -mass * max_descent
        self._mg = mass * GRAVITY_MPS2
        self._mg_vec = np.array([0.0, 0.0, self._mg])
        self._tan_tilt = math.tan(g.max_tilt_rad)
        # the tilt limit can only bind if the largest horizontal force beats the smallest vertical
        self.tilt_limit_can_bind = self.max_accel_mps2 > (GRAVITY_MPS2 - max_descent) * self._tan_tilt
        self._aw_coef = (2.0 / vel_p) / mass
        self._integral_limit = np.concatenate(
            (
                g.velocity_integrator_limit_mps2 / np.maximum(vel_i, 1e-12),
                g.rate_integrator_limit_radps2 / np.maximum(rate_i, 1e-12),
            )
        )
        self._max_rate = np.asarray(g.max_rate_radps, dtype=float)
        self._neg_max_rate = -self._max_rate
        self._max_rotor_speed_sq = params.max_rotor_speed_radps**2
        self._motor_lag = self.mixer.motor_lag

        # state and scratch, all preallocated
        self._loop = np.zeros((m, _LOOP_COLUMNS))
        self._y_cur = np.zeros((m, 6))
        self._y_prev = np.zeros((m, 6))
        self._qq = np.zeros((m, 4, 4))
        self._qq16 = self._qq.reshape(m, 16)
        self._r9 = np.zeros((m, 9))
        self._r3 = self._r9.reshape(m, 3, 3)
        self._body = np.zeros((m, 2, 3))
        self._acc = np.zeros((m, 3))
        self._h = np.zeros(m)
        self._force = np.zeros((m, 3))
        self._aw = np.zeros((m, 3))
        self._sq = np.zeros((m, 3))
        self._s = np.zeros((m, 2))
        self._inv = np.zeros((m, 2))
        self._c = np.zeros(m)
        self._rd3 = np.zeros((m, 3, 3))
        self._rd3_t = self._rd3.transpose(0, 2, 1)
        self._e3 = np.zeros((m, 3, 3))
        self._e9 = self._e3.reshape(m, 9)
        self._rate_sp = np.zeros((m, 3))
        self._tmp6 = np.zeros((m, 6))
        self._rotor_cmd = np.zeros((m, 4))
        self._out_in = np.zeros((m, 7))
        self._wrench = np.zeros((m, 6))

    def reset(self, velocities_mps: np.ndarray | None = None) -> None:
        """Zero the loop state, motors at hover speed (drones placed at rest)."""
        self._loop[:] = 0.0
        self._y_cur[:] = 0.0
        self._y_prev[:] = 0.0
        if velocities_mps is not None:
            self._y_prev[:, 0:3] = velocities_mps
        self.mixer.reset_to_hover()

    @property
    def velocity_integral(self) -> np.ndarray:
        return self._loop[:, _I_VEL]

    @property
    def rate_integral(self) -> np.ndarray:
        return self._loop[:, _I_RATE]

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
        loop = self._loop
        m = state_rows.shape[0]
        q = state_rows[:, 3:7]
        np.multiply(q[:, :, None], q[:, None, :], out=self._qq)
        np.dot(self._qq16, _QUAT_TO_ROT, out=self._r9)
        rot = self._r3
        # body-frame [v, w] in one product: row x @ R = (R^T x)^T
        body = np.matmul(state_rows[:, 7:13].reshape(m, 2, 3), rot, out=self._body)
        velocity = state_rows[:, 7:10]
        rate_body = body[:, 1]

        # differences for the D terms (world velocity, body rate); swap instead of copy
        y = self._y_cur
        y[:, 0:3] = velocity
        y[:, 3:6] = rate_body
        np.subtract(y, self._y_prev, out=loop[:, _DIFFERENCES])
        self._y_cur, self._y_prev = self._y_prev, y

        # 1. velocity PID: mass-scaled acceleration setpoint, unlimited
        np.subtract(velocity_sp, velocity, out=loop[:, _E_VEL])
        acc = np.dot(loop, self._velocity_gain, out=self._acc)

        # 2. limits -> thrust vector F
        force = self._force
        h = self._h
        row_dot(acc[:, 0:2], acc[:, 0:2], out=h)
        np.sqrt(h, out=h)
        np.maximum(h, self._m_amax, out=h)
        np.divide(self._m_amax, h, out=h)  # horizontal scale <= 1
        np.multiply(acc[:, 0:2], h[:, None], out=force[:, 0:2])
        fz = force[:, 2]
        np.maximum(acc[:, 2], self._m_descent, out=fz)
        np.minimum(fz, self._m_amax, out=fz)
        fz += self._mg
        if self.tilt_limit_can_bind:
            h_norm = np.sqrt(row_dot(force[:, 0:2], force[:, 0:2]))
            tilt_scale = np.minimum(1.0, fz * self._tan_tilt / np.maximum(h_norm, 1e-12))
            force[:, 0:2] *= tilt_scale[:, None]
        # tracking anti-windup: integrate e - (2/Kp) (a_unlimited - a_limited)
        aw = np.subtract(acc, force, out=self._aw)
        aw += self._mg_vec
        aw *= self._aw_coef
        np.subtract(loop[:, _E_VEL], aw, out=loop[:, _E_VEL_AW])

        # 3. desired attitude R_d = [b1 b2 b3], b3 = F/|F|, b2 = b3 x x_world / |.|, b1 = b2 x b3;
        # with s = |(F_y, F_z)| and r = |F| its entries are closed-form in F
        sq = np.multiply(force, force, out=self._sq)
        s = self._s
        np.add(sq[:, 1], sq[:, 2], out=s[:, 0])
        np.add(s[:, 0], sq[:, 0], out=s[:, 1])
        np.sqrt(s, out=s)  # [s, r]
        inv = np.divide(1.0, s, out=self._inv)  # [1/s, 1/r]
        rd = self._rd3
        np.multiply(force, inv[:, 1:2], out=rd[:, :, 2])  # b3 = F / r
        np.multiply(s[:, 0], inv[:, 1], out=rd[:, 0, 0])  # b1_x = s / r   (b2_x = 0 stays 0)
        np.multiply(force[:, 2:0:-1], inv[:, 0:1], out=rd[:, 1:3, 1])  # b2 = (0, F_z, F_y) / s ...
        np.negative(rd[:, 2, 1], out=rd[:, 2, 1])  # ... = (0, F_z, -F_y) / s
        c = np.multiply(rd[:, 0, 2], inv[:, 0], out=self._c)  # F_x / (r s)
        np.multiply(force[:, 1:3], c[:, None], out=rd[:, 1:3, 0])
        np.negative(rd[:, 1:3, 0], out=rd[:, 1:3, 0])  # b1_yz = -F_x (F_y, F_z) / (r s)
        row_dot(force, rot[:, :, 2], out=loop[:, _THRUST])  # collective thrust on current body z

        # 4. attitude P -> body-rate setpoint
        np.matmul(self._rd3_t, rot, out=self._e3)
        rate_sp = np.dot(self._e9, self._attitude_gain, out=self._rate_sp)
        np.minimum(rate_sp, self._max_rate, out=rate_sp)
        np.maximum(rate_sp, self._neg_max_rate, out=rate_sp)
        np.subtract(rate_sp, rate_body, out=loop[:, _E_RATE])

        # integrators of both loops, clamped (the velocity loop used last step's value: I_k = I_{k-1} + e dt)
        integrals = loop[:, _INTEGRALS]
        np.multiply(loop[:, _ERRORS_INTEGRATED], self.dt_s, out=self._tmp6)
        integrals += self._tmp6
        np.minimum(integrals, self._integral_limit, out=integrals)
        np.maximum(integrals, -self._integral_limit, out=integrals)

        # 5.-6. rate PID and inverse allocation in one product -> squared rotor speeds
        w_cmd = np.dot(loop, self._rotor_gain, out=self._rotor_cmd)
        np.maximum(w_cmd, 0.0, out=w_cmd)
        np.minimum(w_cmd, self._max_rotor_speed_sq, out=w_cmd)  # = clip thrust to [0, T_max]
        np.sqrt(w_cmd, out=w_cmd)
        speed = self.mixer.rotor_speed_radps
        np.subtract(w_cmd, speed, out=w_cmd)  # first-order motor lag, exact for a held command
        w_cmd *= self._motor_lag
        speed += w_cmd
        out_in = self._out_in
        np.multiply(speed, speed, out=out_in[:, 0:4])
        out_in[:, 4:7] = body[:, 0]
        return np.dot(out_in, self._output_map, out=self._wrench)
