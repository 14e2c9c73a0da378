"""The folded controller matches a plain, step-by-step reading of the cascade and the mixer."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from swarm_env.flight.base import GRAVITY_MPS2
from swarm_env.flight.mixer import RotorMixer, allocation_matrix
from swarm_env.flight.pid import CascadedController, ControllerGains, rotation_matrices
from swarm_env.flight.quadrotor_params import QuadrotorParams

PARAMS = QuadrotorParams.from_urdf()
DT = 1.0 / 240.0


class ReferenceCascade:
    """One drone, written the obvious way (loops, no folding), with the same state conventions."""

    def __init__(self, gains: ControllerGains, max_accel: float) -> None:
        self.g = gains
        self.a_max = max_accel
        self.i_vel = np.zeros(3)  # integral of the anti-windup velocity error
        self.i_rate = np.zeros(3)
        self.v_prev = np.zeros(3)
        self.w_prev = np.zeros(3)
        self.mixer = RotorMixer(PARAMS, 1, DT)
        self.mixer.reset_to_hover()

    def step(self, row: np.ndarray, v_sp: np.ndarray) -> np.ndarray:
        g, m = self.g, PARAMS.mass_kg
        rot = Rotation.from_quat(row[3:7]).as_matrix()
        v, w_world = row[7:10], row[10:13]
        kp, ki, kd = (np.array(x) for x in (g.velocity_p_per_s, g.velocity_i_per_s2, g.velocity_d))
        e = v_sp - v
        acc = kp * e + ki * self.i_vel - kd * (v - self.v_prev) / DT  # uses last step's integral
        self.v_prev = v.copy()
        force = m * (acc + np.array([0.0, 0.0, GRAVITY_MPS2]))
        unlimited = force.copy()
        horiz = np.linalg.norm(force[:2])
        if horiz > m * self.a_max:
            force[:2] *= m * self.a_max / horiz
        descent = min(self.a_max, g.max_descent_accel_fraction_of_g * GRAVITY_MPS2)
        force[2] = min(max(force[2], m * (GRAVITY_MPS2 - descent)), m * (GRAVITY_MPS2 + self.a_max))
        tilt_h = force[2] * math.tan(g.max_tilt_rad)
        if np.linalg.norm(force[:2]) > tilt_h:
            force[:2] *= tilt_h / np.linalg.norm(force[:2])
        e_aw = e - (2.0 / kp) * (unlimited - force) / m
        lim_v = g.velocity_integrator_limit_mps2 / ki
        self.i_vel = np.clip(self.i_vel + e_aw * DT, -lim_v, lim_v)

        f_body = rot.T @ force
        thrust = f_body[2]
        b = f_body / np.linalg.norm(force)
        katt = np.array(g.attitude_p_per_s)
        rate_sp = np.array([-katt[0] * b[1], katt[1] * b[0], -katt[2] * 0.5 * (rot[1, 0] - rot[0, 1])])
        rate_sp = np.clip(rate_sp, -np.array(g.max_rate_radps), np.array(g.max_rate_radps))
        w = rot.T @ w_world
        e_w = rate_sp - w
        rkp, rki, rkd = (np.array(x) for x in (g.rate_p_per_s, g.rate_i_per_s2, g.rate_d))
        lim_r = g.rate_integrator_limit_radps2 / rki
        self.i_rate = np.clip(self.i_rate + e_w * DT, -lim_r, lim_r)
        alpha = rkp * e_w + rki * self.i_rate - rkd * (w - self.w_prev) / DT
        self.w_prev = w.copy()
        torque = np.array(PARAMS.inertia_kgm2) * alpha
        achieved = self.mixer.step(np.concatenate(([thrust], torque))[None, :])[0]
        return np.concatenate(([0.0, 0.0, achieved[0]], achieved[1:4]))


def random_rows(rng: np.random.Generator, m: int) -> np.ndarray:
    quat = Rotation.from_euler("xyz", rng.uniform(-0.4, 0.4, (m, 3))).as_quat()  # x, y, z, w
    return np.hstack((rng.uniform(-5, 5, (m, 3)), quat, rng.uniform(-1.5, 1.5, (m, 3)), rng.uniform(-2, 2, (m, 3))))


@pytest.mark.parametrize("max_accel", [2.0, 6.0])  # 6 m/s^2 exercises the tilt limit path too
def test_folded_controller_matches_the_plain_cascade(max_accel: float) -> None:
    rng = np.random.default_rng(11)
    m = 5
    gains = ControllerGains()
    ctl = CascadedController(PARAMS, m, DT, max_accel, gains)
    ctl.reset()
    refs = [ReferenceCascade(gains, max_accel) for _ in range(m)]
    rows = random_rows(rng, m)
    tilt_bound = 0
    for _ in range(40):
        # a smooth random walk of states, with setpoints that saturate the limits now and then
        rows[:, 7:13] += rng.normal(0, 0.05, (m, 6))
        v_sp = rng.uniform(-2.5, 2.5, (m, 3))
        got = ctl.update(rows, v_sp)
        want = np.array([ref.step(row, sp) for ref, row, sp in zip(refs, rows, v_sp, strict=True)])
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
        f = ctl.thrust_vector_n
        tilt = np.linalg.norm(f[:, :2], axis=1) / f[:, 2]
        assert (tilt <= math.tan(gains.max_tilt_rad) + 1e-9).all()
        tilt_bound += int((tilt > math.tan(gains.max_tilt_rad) - 1e-9).sum())
    assert ctl.tilt_limit_can_bind == (max_accel > 4.0)
    assert (tilt_bound > 0) == ctl.tilt_limit_can_bind


def test_rotation_from_quaternion_matches_scipy() -> None:
    quat = Rotation.random(16, random_state=3).as_quat()
    np.testing.assert_allclose(rotation_matrices(quat), Rotation.from_quat(quat).as_matrix(), atol=1e-12)


def test_mixer_inverts_the_allocation_and_saturates_per_rotor() -> None:
    alloc = allocation_matrix(PARAMS)
    pos = PARAMS.rotor_positions_m
    # rows: thrust, roll, pitch, yaw; rotors: front-right, rear-left, front-left, rear-right
    f = np.array([1.0, 2.0, 3.0, 4.0])
    t_x = sum(pos[i, 1] * f[i] for i in range(4))
    t_y = sum(-pos[i, 0] * f[i] for i in range(4))
    ratio = PARAMS.torque_coeff_nm_per_radps2 / PARAMS.thrust_coeff_n_per_radps2
    t_z = sum(-PARAMS.spin_directions[i] * ratio * f[i] for i in range(4))
    np.testing.assert_allclose(alloc @ f, [10.0, t_x, t_y, t_z])
    mixer = RotorMixer(PARAMS, 2, DT)
    mixer.reset_to_hover()
    hover = PARAMS.mass_kg * GRAVITY_MPS2
    # a feasible wrench held for a long time is reached (motor lag settles)
    wrench = np.array([[hover, 0.01, -0.02, 0.003], [100.0, 0.0, 0.0, 0.0]])
    for _ in range(400):
        out = mixer.step(wrench)
    np.testing.assert_allclose(out[0], wrench[0], rtol=1e-6, atol=1e-9)
    # an infeasible one saturates every rotor at T_max
    np.testing.assert_allclose(mixer.rotor_thrusts_n()[1], PARAMS.max_rotor_thrust_n)
    assert out[1, 0] == pytest.approx(4 * PARAMS.max_rotor_thrust_n)


def test_attitude_loop_levels_a_tilted_drone() -> None:
    """Closed loop on the rigid-body equations (no PyBullet): a 30 degree roll is removed."""
    ctl = CascadedController(PARAMS, 1, DT, 2.0)
    ctl.reset()
    rot = Rotation.from_euler("x", 0.5)
    w = np.zeros(3)
    inertia = np.array(PARAMS.inertia_kgm2)
    for _ in range(480):
        row = np.concatenate((np.zeros(3), rot.as_quat(), np.zeros(3), rot.apply(w)))
        torque = ctl.update(row[None, :], np.zeros((1, 3)))[0, 3:6]
        w = w + DT * (torque - np.cross(w, inertia * w)) / inertia
        rot = rot * Rotation.from_rotvec(w * DT)
    assert np.abs(rot.as_euler("xyz")).max() < 0.01
