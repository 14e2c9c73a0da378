"""Path loss and its gradient against hand-computed values (MATH.md §1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_env.radio import (
    ChannelParams,
    RadioModel,
    log_gain_gradient,
    path_loss_db,
    reference_path_loss_db,
)

# 4π·d0·f/c = 4π · 1 m · 2.4e9 Hz / 299 792 458 m/s = 100.600561; 20·log10(100.600561) = 40.052008 dB
PL0_2G4_DB = 40.052008


def test_reference_loss_at_one_metre_is_40_05_db() -> None:
    assert reference_path_loss_db(ChannelParams()) == pytest.approx(PL0_2G4_DB, abs=1e-4)


def test_free_space_loss_at_1_m_and_10_m() -> None:
    params = ChannelParams(path_loss_exponent=2.0)
    # 10 m: PL0 + 10·2·log10(10) = 40.05 + 20 = 60.05 dB
    assert path_loss_db(1.0, params) == pytest.approx(40.05, abs=0.01)
    assert path_loss_db(10.0, params) == pytest.approx(60.05, abs=0.01)


def test_exponent_attenuation_and_reference_distance_clamp() -> None:
    params = ChannelParams(path_loss_exponent=3.0, extra_attenuation_db=45.0)
    # 10 m, n = 3: 40.05 + 30 + 45 = 115.05 dB; inside d0 the loss stays at PL0 + A_att
    assert path_loss_db(10.0, params) == pytest.approx(PL0_2G4_DB + 30.0 + 45.0, abs=1e-4)
    assert path_loss_db(0.3, params) == pytest.approx(PL0_2G4_DB + 45.0, abs=1e-4)
    assert path_loss_db(0.0, params) == pytest.approx(PL0_2G4_DB + 45.0, abs=1e-4)
    # d0 = 2 m: PL0 = 20·log10(4π·2·f/c) = 40.05 + 6.02; at 20 m add 10·3·log10(10) = 30
    far = ChannelParams(path_loss_exponent=3.0, reference_distance_m=2.0)
    assert path_loss_db(20.0, far) == pytest.approx(PL0_2G4_DB + 20 * math.log10(2.0) + 30.0, abs=1e-4)


def test_general_exponent_uses_the_power_law() -> None:
    params = ChannelParams(path_loss_exponent=2.2)
    # 40 m: 40.05 + 22·log10(40) = 40.05 + 35.244 = 75.296 dB
    assert path_loss_db(40.0, params) == pytest.approx(PL0_2G4_DB + 22.0 * math.log10(40.0), abs=1e-4)


def test_model_gain_is_linear_inverse_of_loss() -> None:
    params = ChannelParams()
    model = RadioModel(params, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    model.reset(3, np.random.default_rng(0))
    positions = np.array([[0.0, 0.0, 2.0], [10.0, 0.0, 2.0], [0.0, 0.5, 2.0]])
    gain = model.gain(positions)
    # 10 m: G = 10^(−6.0052008) = 9.8810e-7; 0.5 m is inside d0: G = 10^(−4.0052008) = 9.8810e-5
    assert gain[0, 1] == pytest.approx(10 ** (-(PL0_2G4_DB + 20.0) / 10), rel=1e-5)
    assert gain[1, 0] == gain[0, 1]
    assert gain[0, 2] == pytest.approx(10 ** (-PL0_2G4_DB / 10), rel=1e-5)
    assert np.all(np.diagonal(gain) == 0.0)
    model.close()


def test_log_gain_gradient_by_hand() -> None:
    params = ChannelParams(path_loss_exponent=3.0)
    positions = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [0.3, 0.4, 0.0]])
    grad = log_gain_gradient(positions, params)
    # a = 0, b = 1: −n·(π_a − π_b)/d² = −3·(−3, −4, 0)/25 = (0.36, 0.48, 0): moving a towards b raises G
    np.testing.assert_allclose(grad[0, 1], [0.36, 0.48, 0.0], atol=1e-12)
    # swapping the roles flips the sign
    np.testing.assert_allclose(grad[1, 0], [-0.36, -0.48, 0.0], atol=1e-12)
    # nodes 0 and 2 are 0.5 m apart, inside d0 = 1 m: flat, so zero
    np.testing.assert_array_equal(grad[0, 2], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(grad[1, 1], [0.0, 0.0, 0.0])


def test_log_gain_gradient_matches_a_difference_quotient_of_the_loss() -> None:
    params = ChannelParams(path_loss_exponent=2.7)
    a = np.array([1.0, 2.0, 3.0])
    b = np.array([7.0, -1.0, 5.0])
    grad = log_gain_gradient(np.stack([a, b]), params)[0, 1]
    step = 1e-6
    for axis in range(3):
        e = np.zeros(3)
        e[axis] = step
        # ln G = −PL·ln(10)/10
        plus = -path_loss_db(np.linalg.norm(a + e - b), params) * math.log(10) / 10
        minus = -path_loss_db(np.linalg.norm(a - e - b), params) * math.log(10) / 10
        assert grad[axis] == pytest.approx((plus - minus) / (2 * step), rel=1e-6)
