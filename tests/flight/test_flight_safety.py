"""The shared safety layer: geofence clamping, wall barrier, separation barrier."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_env.flight import FlightConfig, FlightSetpoints
from swarm_env.flight.guidance import PositionLoop, position_to_velocity
from swarm_env.flight.safety import DENSE_PAIR_SEARCH_MAX_NODES, SafetyFilter, limit_norm


def config(n: int, hold=None, static=None, **kw) -> FlightConfig:
    return FlightConfig(
        bounds_min_m=np.array([0.0, 0.0, 0.0]),
        bounds_max_m=np.array([10.0, 10.0, 4.0]),
        hold=np.zeros(n, bool) if hold is None else np.asarray(hold),
        static=np.zeros(n, bool) if static is None else np.asarray(static),
        **kw,
    )


def test_sanitize_clamps_positions_into_the_safe_box_and_clips_speed() -> None:
    safety = SafetyFilter(config(3))  # wall margin 0.5 m: safe box [0.5, 9.5] x [0.5, 9.5] x [0.5, 3.5]
    sp = FlightSetpoints(np.array([1, 1, 0], np.int8), np.array([[20.0, -3.0, 2.0], [5.0, 5.0, 1.0], [3.0, 4.0, 0.0]]))
    is_position, value = safety.sanitize(sp)
    assert is_position.tolist() == [True, True, False]
    np.testing.assert_array_equal(value[0], [9.5, 0.5, 2.0])
    np.testing.assert_array_equal(value[1], [5.0, 5.0, 1.0])
    np.testing.assert_allclose(value[2], [0.6, 0.8, 0.0])  # 5 m/s scaled to 1 m/s, direction kept


def test_wall_normal_component_is_zero_at_the_margin_and_pushes_back_beyond() -> None:
    safety = SafetyFilter(config(3))
    pos = np.array([[9.5, 2.0, 2.0], [9.8, 8.0, 2.0], [5.0, 5.0, 0.3]])
    vel = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.5, 0.0, -0.8]])
    out = safety.filter_velocity(pos, vel.copy())
    assert out[0, 0] == pytest.approx(0.0, abs=1e-12)  # at the face: no outward motion
    assert out[1, 0] == pytest.approx(-0.6)  # 0.3 m beyond the face: pushed back in at k gap
    assert out[2, 2] == pytest.approx(0.4)  # 0.2 m below the floor face: up at 0.4 m/s
    assert out[2, 0] == pytest.approx(0.5)  # tangential motion untouched
    # inward motion at the face is allowed
    inward = safety.filter_velocity(pos, np.array([[-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    assert inward[0, 0] == -1.0 and inward[2, 2] == 1.0


def test_head_on_pair_may_only_close_at_the_barrier_rate() -> None:
    cfg = config(2)
    safety = SafetyFilter(cfg)
    for gap in (0.0, 0.1, 0.4, 0.9):
        d = cfg.min_separation_m + gap
        pos = np.array([[5.0 - d / 2, 5.0, 2.0], [5.0 + d / 2, 5.0, 2.0]])
        out = safety.filter_velocity(pos, np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]))
        closing = out[0, 0] - out[1, 0]
        # pair barrier min(k gap, sqrt(4 a_b gap)) with k = 2 /s, a_b = 1 m/s^2
        assert closing <= min(2.0 * gap, np.sqrt(4.0 * gap)) + 1e-12
        assert out[0, 0] == pytest.approx(-out[1, 0])  # each takes half
    safety.reset()
    # overlapping at start: pushed apart
    pos = np.array([[5.0, 5.0, 2.0], [5.5, 5.0, 2.0]])
    out = safety.filter_velocity(pos, np.zeros((2, 3)))
    assert out[0, 0] < 0.0 < out[1, 0]


def test_hold_and_static_nodes_are_obstacles_and_never_altered() -> None:
    cfg = config(3, hold=[False, True, False], static=[False, False, True])
    safety = SafetyFilter(cfg)
    pos = np.array([[5.0, 5.0, 2.0], [6.05, 5.0, 2.0], [5.0, 6.05, 2.0]])
    vel = np.array([[1.0, 1.0, 0.0], [0.3, 0.0, 0.0], [0.0, -0.2, 0.0]]) / np.sqrt(2.0)
    out = safety.filter_velocity(pos, vel.copy())
    np.testing.assert_array_equal(out[1:], vel[1:])
    # against an obstacle the free node takes the whole barrier: k * 0.05 = 0.1 m/s toward each
    assert out[0, 0] <= 0.1 + 1e-12 and out[0, 1] <= 0.1 + 1e-12


def _check_constraints(safety: SafetyFilter, pos: np.ndarray, out: np.ndarray) -> None:
    cfg = safety.config
    free = cfg.free
    speed = np.linalg.norm(out[free], axis=1)
    assert (speed <= cfg.max_speed_mps + 1e-9).all()
    k, a_b = safety.gain_per_s, safety.braking_accel_mps2
    n = len(pos)
    for i in np.flatnonzero(free):
        for j in range(n):
            if i == j:
                continue
            diff = pos[i] - pos[j]
            dist = np.linalg.norm(diff)
            gap = dist - safety.separation_m
            if gap < 0:
                continue  # overlap: push-apart is best effort
            lin, sq = (0.5 * k, a_b) if free[j] else (k, 2 * a_b)
            allowed = min(lin * gap, np.sqrt(sq * gap))
            assert out[i] @ (diff / dist) >= -allowed - 1e-9, (i, j)
        # walls: outward speed at most k * gap for nodes inside the safe box
        upper = k * (safety.safe_max_m - pos[i])
        lower = -k * (pos[i] - safety.safe_min_m)
        inside = (pos[i] >= safety.safe_min_m).all() and (pos[i] <= safety.safe_max_m).all()
        if inside:
            assert (out[i] <= upper + 1e-9).all() and (out[i] >= lower - 1e-9).all()


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 12),
    spread=st.floats(1.0, 6.0),
)
def test_filtered_velocity_satisfies_every_constraint(seed: int, n: int, spread: float) -> None:
    rng = np.random.default_rng(seed)
    hold = rng.random(n) < 0.2
    static = ~hold & (rng.random(n) < 0.1)
    cfg = config(n, hold=hold, static=static)
    safety = SafetyFilter(cfg)
    # random placement; nodes closer than the separation are moved apart (overlap is a start-up case)
    pos = np.empty((0, 3))
    while len(pos) < n:
        cand = np.array([5.0, 5.0, 2.0]) + rng.uniform(-1, 1, 3) * np.array([spread, spread, 1.5])
        if len(pos) == 0 or np.linalg.norm(pos - cand, axis=1).min() > safety.separation_m:
            pos = np.vstack((pos, cand))
    vel = limit_norm(rng.normal(size=(n, 3)), cfg.max_speed_mps)
    out = safety.filter_velocity(pos, vel.copy())
    _check_constraints(safety, pos, out)
    np.testing.assert_array_equal(out[~cfg.free], vel[~cfg.free])


def test_large_swarm_uses_the_kd_tree_and_finds_the_same_pairs() -> None:
    n = DENSE_PAIR_SEARCH_MAX_NODES + 44
    rng = np.random.default_rng(3)
    cfg = FlightConfig(np.zeros(3), np.array([60.0, 60.0, 10.0]), np.zeros(n, bool), np.zeros(n, bool))
    pos = rng.uniform([1, 1, 1], [59, 59, 9], size=(n, 3))
    big = SafetyFilter(cfg)
    big._rebuild(pos)
    dense = SafetyFilter(cfg)
    diff = pos[:, None] - pos[None]
    radius = dense._pair_reach_m + dense.skin_m
    i, j = np.nonzero(np.triu(np.einsum("ijk,ijk->ij", diff, diff) < radius**2, k=1))
    expected = sorted({(a, b) for a, b in zip(i, j, strict=True)} | {(b, a) for a, b in zip(i, j, strict=True)})
    found = sorted(zip(big._src.tolist(), big._oth.tolist(), strict=True))
    assert found == expected
    vel = limit_norm(rng.normal(size=(n, 3)), 1.0)
    out = big.filter_velocity(pos, vel.copy())
    close = np.linalg.norm(diff, axis=2)[~np.eye(n, dtype=bool)].min() > big.separation_m
    if close:
        _check_constraints(big, pos, out)


def test_position_loop_saturates_and_brakes() -> None:
    err = np.array([[0.1, 0.0, 0.0], [3.0, 4.0, 0.0], [0.0, 0.0, 0.0]])
    v = position_to_velocity(err, gain_per_s=2.0, max_speed_mps=1.0, braking_accel_mps2=1.0)
    np.testing.assert_allclose(v, [[0.2, 0.0, 0.0], [0.6, 0.8, 0.0], [0.0, 0.0, 0.0]])
    # K v_max > 2 a_b: the braking curve sqrt(2 a_b d) binds between 2 a_b / K^2 and v_max^2 / (2 a_b)
    v = position_to_velocity(np.array([[1.0, 0.0, 0.0]]), 4.0, 3.0, 1.0)
    assert v[0, 0] == pytest.approx(np.sqrt(2.0))
    loop = PositionLoop(2, 2.0, 1.0, 1.0)
    loop.set_targets(np.array([True, False]), np.array([[1.0, 0.0, 0.0], [0.0, 0.5, 0.0]]))
    cmd = loop.velocity_command(np.zeros((2, 3)))
    np.testing.assert_allclose(cmd, [[1.0, 0.0, 0.0], [0.0, 0.5, 0.0]])
