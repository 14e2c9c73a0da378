"""Kinematic backend: exact speed and acceleration limits, setpoint behaviour, safety, scale."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env.flight import FlightConfig, FlightSetpoints, make_flight_backend
from swarm_env.flight.kinematic import KinematicBackend

RNG = np.random.default_rng(0)


def room(n: int, hold=None, static=None, **kw) -> FlightConfig:
    return FlightConfig(
        bounds_min_m=np.array([-10.0, -10.0, 0.0]),
        bounds_max_m=np.array([10.0, 10.0, 6.0]),
        hold=np.zeros(n, bool) if hold is None else np.asarray(hold),
        static=np.zeros(n, bool) if static is None else np.asarray(static),
        **kw,
    )


def trajectory(backend, steps: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    pos, vel = [], []
    for _ in range(steps):
        s = backend.advance(dt)
        pos.append(s.positions_m)
        vel.append(s.velocities_mps)
    return np.array(pos), np.array(vel)


def test_speed_and_acceleration_limits_are_exact() -> None:
    cfg = room(6, max_speed_mps=1.5, max_accel_mps2=2.5)
    b = KinematicBackend(cfg)
    b.reset(np.array([[-4.0, -4.0, 2.0], [4.0, 4.0, 2.0], [0, 4, 3], [4, 0, 1], [-4, 4, 2], [4, -4, 4]]), RNG)
    dt = cfg.physics_dt_s
    speeds, accels = [], []
    prev = b.state().velocities_mps
    for k in range(4):
        # violent setpoints: reversals, far targets, mixed modes
        value = np.array([[9, 9, 5], [-9, -9, 1], [3, -3, 0], [-20, 0, 0], [0, 0, 9], [5, 5, -5.0]])
        mode = np.array([k % 2, 1, 0, (k + 1) % 2, 0, 1], np.int8)
        b.apply(FlightSetpoints(mode, value * (-1) ** k))
        for _ in range(300):
            v = b.advance(dt).velocities_mps
            speeds.append(np.linalg.norm(v, axis=1))
            accels.append(np.linalg.norm(v - prev, axis=1) / dt)
            prev = v
    assert np.max(speeds) <= 1.5 * (1 + 1e-12)
    assert np.max(accels) <= 2.5 * (1 + 1e-9)
    assert np.max(speeds) > 1.49 and np.max(accels) > 2.49  # the limits are reached, not avoided


def test_position_step_reaches_target_without_overshoot() -> None:
    b = make_flight_backend("kinematic", room(1))
    b.reset(np.array([[0.0, 0.0, 2.0]]), RNG)
    b.apply(FlightSetpoints.positions(np.array([[1.0, 0.0, 2.0]])))
    pos, _ = trajectory(b, 240 * 3, 1 / 240)
    x = pos[:, 0, 0]
    assert x.max() <= 1.0 + 1e-12
    assert abs(x[-1] - 1.0) < 1e-2  # exponential tail: 0.5 m e^(-2 /s * 2.25 s) = 5.6 mm
    t_in_band = np.argmax(np.abs(x - 1.0) < 0.05) / 240
    assert t_in_band < 2.0  # 0.5 s accelerate, cruise at 1 m/s, exponential tail at K = 2 /s


def test_velocity_setpoint_is_tracked_exactly_after_the_ramp() -> None:
    b = make_flight_backend("kinematic", room(1))
    b.reset(np.array([[0.0, 0.0, 2.0]]), RNG)
    b.apply(FlightSetpoints.velocities(np.array([[0.6, -0.3, 0.2]])))
    _, vel = trajectory(b, 120, 1 / 240)
    np.testing.assert_allclose(vel[-1, 0], [0.6, -0.3, 0.2], atol=1e-12)


def test_hold_and_static_nodes_never_move_while_others_fly() -> None:
    hold = np.array([True, False, False])
    static = np.array([False, False, True])
    b = make_flight_backend("kinematic", room(3, hold=hold, static=static))
    start = np.array([[0.0, 0.0, 2.0], [3.0, 0.0, 2.0], [-3.0, 2.0, 0.0]])
    b.reset(start, RNG)
    b.apply(FlightSetpoints.velocities(np.array([[1.0, 0, 0], [0, 1.0, 0], [1.0, 1.0, 1.0]])))
    pos, vel = trajectory(b, 480, 1 / 240)
    np.testing.assert_array_equal(pos[:, 0], np.broadcast_to(start[0], pos[:, 0].shape))
    np.testing.assert_array_equal(pos[:, 2], np.broadcast_to(start[2], pos[:, 2].shape))
    assert (vel[:, [0, 2]] == 0.0).all()
    assert pos[-1, 1, 1] > 1.5  # the free node did fly


def test_bounds_hold_when_commanded_outside() -> None:
    cfg = room(2)
    b = make_flight_backend("kinematic", cfg)
    b.reset(np.array([[8.0, 0.0, 1.0], [0.0, 8.0, 5.0]]), RNG)
    b.apply(FlightSetpoints(np.array([0, 1], np.int8), np.array([[1.0, 0.0, -1.0], [0.0, 30.0, 30.0]])))
    pos, _ = trajectory(b, 240 * 8, 1 / 240)
    margin = 0.5
    assert (pos >= cfg.bounds_min_m + margin - 1e-9).all()
    assert (pos <= cfg.bounds_max_m - margin + 1e-9).all()
    np.testing.assert_allclose(pos[-1, 1], [0.0, 9.5, 5.5], atol=1e-3)  # clamped target reached


def test_separation_holds_head_on_and_in_a_crowd() -> None:
    cfg = room(2)
    b = make_flight_backend("kinematic", cfg)
    b.reset(np.array([[-3.0, 0.0, 2.0], [3.0, 0.0, 2.0]]), RNG)
    b.apply(FlightSetpoints.positions(np.array([[3.0, 0.0, 2.0], [-3.0, 0.0, 2.0]])))
    pos, _ = trajectory(b, 240 * 8, 1 / 240)
    assert np.linalg.norm(pos[:, 0] - pos[:, 1], axis=1).min() >= cfg.min_separation_m - 1e-9

    n = 24
    crowd = room(n, hold=np.arange(n) % 6 == 0)
    b = make_flight_backend("kinematic", crowd)
    grid = np.stack(np.meshgrid(np.arange(6) * 2.5 - 6, np.arange(4) * 2.5 - 4, [2.0]), -1).reshape(-1, 3)
    b.reset(grid, np.random.default_rng(1))
    # everyone heads for the origin
    b.apply(FlightSetpoints.positions(np.tile([0.0, 0.0, 2.0], (n, 1))))
    pos, _ = trajectory(b, 240 * 6, 1 / 240)
    d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1) + np.eye(n) * 99
    assert d.min() >= crowd.min_separation_m - 1e-6


def test_deterministic_bitwise() -> None:
    def run() -> np.ndarray:
        b = make_flight_backend("kinematic", room(8, hold=np.arange(8) % 3 == 0))
        r = np.random.default_rng(7)
        b.reset(r.uniform([-8, -8, 1], [8, 8, 5], size=(8, 3)), r)
        out = []
        for _ in range(5):
            b.apply(FlightSetpoints(r.integers(0, 2, 8).astype(np.int8), r.uniform(-3, 3, size=(8, 3))))
            out.append(b.advance(0.5).positions_m)
        return np.array(out)

    np.testing.assert_array_equal(run(), run())


def test_five_hundred_nodes_in_one_vectorized_step() -> None:
    n = 500
    side = 25
    idx = np.arange(n)
    home = np.stack(((idx % side) * 3.0, (idx // side) * 3.0, np.full(n, 3.0)), axis=1)
    cfg = FlightConfig(np.array([-2.0, -2.0, 0.0]), np.array([76.0, 61.0, 8.0]), idx % 5 == 0, np.zeros(n, bool))
    b = make_flight_backend("kinematic", cfg)
    b.reset(home, np.random.default_rng(0))
    r = np.random.default_rng(1)
    b.apply(FlightSetpoints.velocities(r.uniform(-1, 1, size=(n, 3))))
    state = b.advance(1.0)
    assert state.positions_m.shape == (n, 3) and state.time_s == pytest.approx(1.0)
    assert (np.linalg.norm(state.velocities_mps, axis=1) <= 1.0 + 1e-12).all()
    moved = np.linalg.norm(state.positions_m - home, axis=1)
    assert (moved[cfg.hold] == 0).all() and (moved[~cfg.hold] > 0).all()


def test_set_velocities_continues_a_flight_in_progress() -> None:
    cfg = room(1, max_speed_mps=1.0, max_accel_mps2=2.0)
    b = KinematicBackend(cfg)
    b.reset(np.array([[0.0, 0.0, 2.0]]), RNG)
    b.set_velocities(np.array([[1.0, 0.0, 0.0]]))
    b.apply(FlightSetpoints.velocities(np.array([[1.0, 0.0, 0.0]])))
    s = b.advance(1.0)  # already at the commanded speed: no acceleration phase, exactly 1 m
    np.testing.assert_allclose(s.positions_m[0], [1.0, 0.0, 2.0], atol=1e-12)
    b.set_velocities(np.array([[-1.0, 0.0, 0.0]]))  # reversing at 2 m/s²: 1 s to stop and come back
    s = b.advance(1.0)
    np.testing.assert_allclose(s.positions_m[0], [1.0, 0.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(s.velocities_mps[0], [1.0, 0.0, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match="velocities_mps"):
        b.set_velocities(np.array([1.0, 0.0]))
