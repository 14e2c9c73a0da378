"""PyBullet backend: hover, step response, velocity tracking, hold/static nodes, safety, determinism.

Step-response band: settled = within 5 cm of the target and staying there. Velocity tracking is
judged on the last second of a 4 s run (steady-state error below 2 cm/s).
"""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from swarm_env.flight import FlightConfig, FlightSetpoints, make_flight_backend
from swarm_env.flight.pybullet_backend import PyBulletBackend
from swarm_env.flight.quadrotor_params import QuadrotorParams, default_urdf_path

HZ = 240


def room(n: int, hold=None, static=None, **kw) -> FlightConfig:
    return FlightConfig(
        bounds_min_m=np.array([-10.0, -10.0, 0.0]),
        bounds_max_m=np.array([10.0, 10.0, 6.0]),
        hold=np.zeros(n, bool) if hold is None else np.asarray(hold),
        static=np.zeros(n, bool) if static is None else np.asarray(static),
        **kw,
    )


@pytest.fixture
def backends():
    made: list[PyBulletBackend] = []

    def make(cfg: FlightConfig) -> PyBulletBackend:
        b = make_flight_backend("pybullet", cfg)
        made.append(b)  # type: ignore[arg-type]
        return b  # type: ignore[return-value]

    yield make
    for b in made:
        b.close()


def run(backend, seconds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pos, vel, rpy = [], [], []
    for _ in range(round(seconds * HZ)):
        s = backend.advance(1.0 / HZ)
        pos.append(s.positions_m)
        vel.append(s.velocities_mps)
        rpy.append(s.attitude_rpy_rad)
    return np.array(pos), np.array(vel), np.array(rpy)


def settling_time(x: np.ndarray, target: float, band: float) -> float:
    outside = np.flatnonzero(np.abs(x - target) > band)
    return 0.0 if outside.size == 0 else (outside[-1] + 1) / HZ


def test_urdf_is_the_source_of_mass_inertia_and_rotor_constants(backends) -> None:
    b = backends(room(1))
    b.reset(np.array([[0.0, 0.0, 2.0]]), np.random.default_rng(0))
    info = p.getDynamicsInfo(b.body_ids[0], -1, physicsClientId=b.client_id)
    params = QuadrotorParams.from_urdf()
    assert info[0] == pytest.approx(params.mass_kg)
    np.testing.assert_allclose(info[2], params.inertia_kgm2)  # not the collision box's inertia
    assert 1.0 <= params.mass_kg <= 1.3
    assert 2 * params.arm_length_m == pytest.approx(0.36)
    assert 1.8 < params.thrust_to_weight < 3.0
    assert params.hover_rotor_thrust_n < 0.5 * params.max_rotor_thrust_n


def test_hover_holds_altitude_within_5_cm_for_10_s(backends) -> None:
    b = backends(room(2, hold=[True, False]))
    start = np.array([[0.0, 0.0, 2.0], [3.0, 0.0, 1.0]])
    b.reset(start, np.random.default_rng(0))
    b.apply(FlightSetpoints.positions(start))
    pos, _, rpy = run(b, 10.0)
    assert np.abs(pos[:, :, 2] - start[:, 2]).max() < 0.05
    assert np.abs(pos - start).max() < 0.05
    assert np.abs(rpy).max() < 0.01
    # the motors carry the weight: four rotors near mg / 4 each
    thrusts = b.rotor_thrusts_n()
    np.testing.assert_allclose(thrusts, b.params.hover_rotor_thrust_n, rtol=0.02)


@pytest.mark.parametrize("axis", [0, 2])
def test_one_metre_step_settles_within_3_s_with_little_overshoot(backends, axis: int) -> None:
    b = backends(room(1))
    start = np.array([[0.0, 0.0, 2.0]])
    b.reset(start, np.random.default_rng(0))
    target = start.copy()
    target[0, axis] += 1.0
    b.apply(FlightSetpoints.positions(target))
    pos, _, _ = run(b, 5.0)
    x = pos[:, 0, axis] - start[0, axis]
    overshoot = x.max() - 1.0
    assert overshoot < 0.2  # required; measured about -1 % (no overshoot)
    assert settling_time(x, 1.0, 0.05) < 3.0  # measured about 1.5 s
    rise = (np.argmax(x > 0.9) - np.argmax(x > 0.1)) / HZ
    assert 0.5 < rise < 1.5  # speed-limited at 1 m/s: 0.8 m cannot take less than 0.8 s
    others = [k for k in range(3) if k != axis]
    assert np.abs(pos[:, 0, others] - start[0, others]).max() < 0.05


def test_velocity_setpoint_tracked_with_small_steady_state_error(backends) -> None:
    b = backends(room(1))
    b.reset(np.array([[-5.0, 0.0, 2.0]]), np.random.default_rng(0))
    v_sp = np.array([[0.6, 0.4, 0.2]])
    b.apply(FlightSetpoints.velocities(v_sp))
    _, vel, _ = run(b, 4.0)
    error = np.abs(vel[-HZ:, 0] - v_sp[0]).max()
    assert error < 0.02  # measured below 1 cm/s


def test_hold_nodes_stay_put_while_others_move(backends) -> None:
    hold = np.array([True, False, True, False])
    b = backends(room(4, hold=hold))
    start = np.array([[0.0, 0.0, 2.0], [3.0, 0.0, 2.0], [0.0, 3.0, 2.0], [-3.0, -3.0, 2.0]])
    b.reset(start, np.random.default_rng(0))
    b.apply(FlightSetpoints.velocities(np.array([[1.0, 0, 0], [0, 0.8, 0.3], [0, 0, 1.0], [-0.5, 0.5, 0]])))
    pos, _, _ = run(b, 3.0)
    assert np.abs(pos[:, hold] - start[hold]).max() < 0.01
    assert np.linalg.norm(pos[-1, ~hold] - start[~hold], axis=1).min() > 1.0


def test_static_nodes_never_move(backends) -> None:
    static = np.array([False, True])
    b = backends(room(2, static=static))
    start = np.array([[0.0, 0.0, 2.0], [3.0, 0.0, 0.0]])
    b.reset(start, np.random.default_rng(0))
    b.apply(FlightSetpoints.velocities(np.array([[0.5, 0.0, 0.0], [1.0, 1.0, 1.0]])))
    pos, vel, _ = run(b, 2.0)
    assert (pos[:, 1] == start[1]).all() and (vel[:, 1] == 0.0).all()
    assert len(b.body_ids) == 1  # only the aircraft is integrated


def test_bounds_hold_when_commanded_outside(backends) -> None:
    cfg = room(2)
    b = backends(cfg)
    b.reset(np.array([[8.0, 0.0, 1.0], [0.0, 8.0, 5.0]]), np.random.default_rng(0))
    b.apply(FlightSetpoints(np.array([0, 1], np.int8), np.array([[1.0, 0.0, -1.0], [0.0, 30.0, 30.0]])))
    pos, _, _ = run(b, 6.0)
    assert (pos > cfg.bounds_min_m).all() and (pos < cfg.bounds_max_m).all()
    # the geofence keeps the wall margin (0.5 m) up to a few centimetres of tracking lag
    assert (pos >= cfg.bounds_min_m + 0.45).all() and (pos <= cfg.bounds_max_m - 0.45).all()
    np.testing.assert_allclose(pos[-1, 1], [0.0, 9.5, 5.5], atol=0.02)


def test_separation_holds_when_two_drones_are_commanded_into_each_other(backends) -> None:
    cfg = room(3, hold=[False, False, True])
    b = backends(cfg)
    b.reset(np.array([[-2.0, 0.0, 2.0], [2.0, 0.0, 2.0], [0.0, 3.0, 2.0]]), np.random.default_rng(0))
    b.apply(FlightSetpoints.velocities(np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 0, 0]])))
    pos, _, _ = run(b, 5.0)
    assert np.linalg.norm(pos[:, 0] - pos[:, 1], axis=1).min() >= cfg.min_separation_m
    # and into a hold-mode drone (an obstacle: the mover keeps the whole distance)
    b.apply(FlightSetpoints.positions(np.array([[0.0, 3.0, 2.0], [2.0, 0.0, 2.0], [0, 0, 0]])))
    pos, _, _ = run(b, 6.0)
    assert np.linalg.norm(pos[:, 0] - pos[:, 2], axis=1).min() >= cfg.min_separation_m


def test_deterministic_across_two_fresh_resets(backends) -> None:
    cfg = room(4, hold=[True, False, False, False])
    b = backends(cfg)

    def trace() -> np.ndarray:
        r = np.random.default_rng(5)
        b.reset(np.array([[0.0, 0.0, 2.0], [3, 0, 2], [0, 3, 2], [-3, -3, 3]]), r)
        out = []
        for _ in range(4):
            b.apply(FlightSetpoints(r.integers(0, 2, 4).astype(np.int8), r.uniform(-2, 2, (4, 3))))
            s = b.advance(0.5)
            out.append(np.concatenate((s.positions_m, s.velocities_mps, s.attitude_rpy_rad)))
        return np.array(out)

    first = trace()
    np.testing.assert_array_equal(first, trace())
    b = backends(cfg)  # a second backend with its own physics client
    np.testing.assert_array_equal(first, trace())


def test_link_frame_torque_acts_about_body_axes() -> None:
    """The backend applies body-frame torques with LINK_FRAME; check PyBullet's frame convention."""
    client = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, 0, physicsClientId=client)
        yawed = p.getQuaternionFromEuler([0.0, 0.0, np.pi / 2])
        flags = p.URDF_USE_INERTIA_FROM_FILE
        body = p.loadURDF(str(default_urdf_path()), [0, 0, 1], yawed, flags=flags, physicsClientId=client)
        p.changeDynamics(body, -1, linearDamping=0, angularDamping=0, physicsClientId=client)
        p.applyExternalTorque(body, -1, [0.01, 0.0, 0.0], p.LINK_FRAME, physicsClientId=client)
        p.applyExternalForce(body, -1, [1.0, 0.0, 0.0], [0, 0, 0], p.LINK_FRAME, physicsClientId=client)
        p.stepSimulation(physicsClientId=client)
        lin, ang = p.getBaseVelocity(body, physicsClientId=client)
        # body x points along world y after a 90 degree yaw
        assert abs(ang[1]) > 1e-4 and abs(ang[0]) < 1e-12
        assert abs(lin[1]) > 1e-4 and abs(lin[0]) < 1e-12
    finally:
        p.disconnect(client)
