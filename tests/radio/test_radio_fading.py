"""Shadowing (frozen, symmetric, seeded) and Rician fading (per evaluation)."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env.radio import ChannelParams, RadioModel, draw_rician_power_gain, draw_shadowing_db, path_loss_db


def test_shadowing_is_symmetric_seeded_and_has_sigma() -> None:
    a = draw_shadowing_db(200, 6.0, np.random.default_rng(1))
    b = draw_shadowing_db(200, 6.0, np.random.default_rng(1))
    c = draw_shadowing_db(200, 6.0, np.random.default_rng(2))
    np.testing.assert_array_equal(a, a.T)
    assert np.all(np.diagonal(a) == 0.0)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    upper = a[np.triu_indices(200, k=1)]  # 19 900 independent draws
    assert upper.std() == pytest.approx(6.0, rel=0.03)
    assert abs(upper.mean()) < 0.15  # 3 standard errors: 3·6/√19900 = 0.13


def test_no_shadowing_draws_nothing() -> None:
    rng = np.random.default_rng(5)
    np.testing.assert_array_equal(draw_shadowing_db(4, 0.0, rng), np.zeros((4, 4)))
    assert rng.random() == np.random.default_rng(5).random()


def _shadowing_seen_by_model(seed: int, positions: np.ndarray) -> np.ndarray:
    params = ChannelParams(shadowing_sigma_db=6.0)
    with RadioModel(params, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)) as model:
        model.reset(positions.shape[0], np.random.default_rng(seed))
        gain = model.gain(positions).astype(np.float64)
        # frozen: moving the nodes changes the distance term only
        moved = positions + 1.5
        gain_moved = model.gain(moved).astype(np.float64)
    d = np.linalg.norm(positions[:, None] - positions[None], axis=2)
    with np.errstate(divide="ignore"):
        x_db = -10 * np.log10(gain) - path_loss_db(d, params)
        x_moved_db = -10 * np.log10(gain_moved) - path_loss_db(d, params)  # same distances: a shift
    np.fill_diagonal(x_db, 0.0)
    np.fill_diagonal(x_moved_db, 0.0)
    np.testing.assert_allclose(x_db, x_moved_db, atol=1e-4)
    return x_db


def test_model_shadowing_is_frozen_symmetric_and_seeded() -> None:
    positions = np.random.default_rng(0).uniform(0, 50, (40, 3))
    x1 = _shadowing_seen_by_model(11, positions)
    x2 = _shadowing_seen_by_model(11, positions)
    x3 = _shadowing_seen_by_model(12, positions)
    np.testing.assert_allclose(x1, x1.T, atol=1e-4)
    np.testing.assert_allclose(x1, x2, atol=1e-9)
    assert np.abs(x1 - x3).max() > 1.0
    assert x1[np.triu_indices(40, k=1)].std() == pytest.approx(6.0, rel=0.15)


def test_rician_power_gain_statistics() -> None:
    gain = draw_rician_power_gain(300, 10.0, np.random.default_rng(3), dtype=np.float64)
    np.testing.assert_array_equal(gain, gain.T)
    upper = gain[np.triu_indices(300, k=1)]  # 44 850 draws
    # E|h|² = 1; Var|h|² = (1 + 2K)/(1 + K)² = 21/121 = 0.1736 for K = 10 dB
    assert upper.mean() == pytest.approx(1.0, abs=0.01)
    assert upper.var() == pytest.approx(21 / 121, rel=0.05)
    assert np.all(upper > 0)


def test_model_fading_changes_per_call_and_is_seeded() -> None:
    params = ChannelParams(fading="rician", rician_k_db=6.0)
    positions = np.random.default_rng(0).uniform(0, 20, (6, 3))
    with RadioModel(params, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)) as model:
        model.reset(6, np.random.default_rng(1))
        g1 = model.gain(positions)
        g2 = model.gain(positions)
        g3 = model.gain(positions, np.random.default_rng(9))
        g4 = model.gain(positions, np.random.default_rng(9))
    assert not np.array_equal(g1, g2)
    np.testing.assert_array_equal(g3, g4)
    np.testing.assert_array_equal(g1, g1.T)
    assert np.all(np.diagonal(g1) == 0.0)
