"""Calibration from gains alone: the Foschini–Miljanic figure against independent computations, and a
hand-worked link budget."""

from __future__ import annotations

import math

import numpy as np
import pytest

import swarm_env
from swarm_env import scenarios
from swarm_env.radio.noise import noise_w
from swarm_env.scenarios.calibration import best_common_sir_db, calibrate, check_criteria


def test_two_links_best_common_sir_is_the_closed_form():
    g = np.array([1e-6, 4e-7])
    f = np.array([[0.0, 2e-8], [5e-8, 0.0]])
    expected = 10 * math.log10(math.sqrt(g[0] * g[1] / (f[0, 1] * f[1, 0])))
    assert best_common_sir_db(g, f) == pytest.approx(expected, abs=1e-9)


def test_best_common_sir_is_the_max_min_sir_over_power_vectors():
    rng = np.random.default_rng(3)
    for _ in range(20):
        m = 4
        g = rng.uniform(0.5, 2.0, m)
        f = rng.uniform(0.0, 0.3, (m, m))
        np.fill_diagonal(f, 0.0)
        target = best_common_sir_db(g, f)
        # Foschini–Miljanic power iteration (noise-free) equalizes every SIR at 1/rho
        p = np.ones(m)
        for _ in range(500):
            p = (f @ p) / g
            p /= p.max()
        sir = g * p / (f @ p)
        assert 10 * np.log10(sir) == pytest.approx(np.full(m, target), abs=1e-6)
        # and no positive power vector does better on its worst link
        for _ in range(200):
            q = rng.uniform(0.01, 1.0, m)
            assert 10 * np.log10(np.min(g * q / (f @ q))) <= target + 1e-9


def test_toy_direct_link_budget_by_hand():
    sc = scenarios.get("toy")
    cal = calibrate(sc, 0)
    a, e = sc.index_of("A"), sc.index_of("E")
    d = math.dist(sc.nodes[a].position_m, sc.nodes[e].position_m)
    path_loss_db = 20 * math.log10(4 * math.pi * 2.4e9 / 299_792_458.0) + 20 * math.log10(d) + 48.5
    noise_dbm = 10 * math.log10(noise_w(sc.channel) * 1e3)
    assert cal.snr_db(a, e) == pytest.approx(10.0 - path_loss_db - noise_dbm, abs=0.01)
    assert not cal.candidate[a, e]  # out of radio range (12 dB rule)


def test_criteria_report_by_name_and_reject_unknown_ones():
    cal = calibrate(scenarios.get("toy"), 0)
    (multi_hop,) = check_criteria(cal, ["multi_hop"])
    assert multi_hop.holds and "direct" in multi_hop.detail
    with pytest.raises(ValueError, match="criterion: got 'bogus'"):
        check_criteria(cal, ["bogus"])


def test_best_common_sinr_in_the_power_box_by_brute_force():
    from swarm_env.scenarios.calibration import best_common_sinr_db

    rng = np.random.default_rng(11)
    for _ in range(5):
        g = rng.uniform(1.0, 5.0, 2)
        f = np.array([[0.0, rng.uniform(0.05, 0.5)], [rng.uniform(0.05, 0.5), 0.0]])
        noise, lo, hi = 0.05, np.array([0.01, 0.01]), np.array([1.0, 1.0])
        grid = np.geomspace(0.01, 1.0, 400)
        p1, p2 = np.meshgrid(grid, grid, indexing="ij")
        s1 = g[0] * p1 / (noise + f[0, 1] * p2)
        s2 = g[1] * p2 / (noise + f[1, 0] * p1)
        brute = 10 * np.log10(np.max(np.minimum(s1, s2)))
        assert best_common_sinr_db(g, f, noise, lo, hi) == pytest.approx(brute, abs=0.06)


@pytest.mark.parametrize("name", ["toy_fdm", "s1_fdm", "s2_fdm", "s3_fdm", "s4_fdm", "s5_fdm", "s6_fdm"])
def test_each_fdm_scenario_meets_the_criteria_it_states(name):
    """MATH.md §5's criteria, from gains alone, on each designed geometry (mean gains)."""
    from swarm_env.scenarios.calibration import CRITERIA

    sc = scenarios.get(name)
    results = check_criteria(calibrate(sc, None))
    assert [c.name for c in results] == list(CRITERIA[name])
    failing = [f"{c.name}: {c.detail}" for c in results if not c.holds]
    assert not failing, failing


def test_fdm_chamber_seeds_are_real_repetitions():
    """No shadowing in the anechoic chamber: the seeds differ by where the drones were placed and by
    the radios' reading errors."""
    env = swarm_env.parallel_env("s5_fdm", physics="kinematic", max_periods=3)
    starts, readings = [], []
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        starts.append(env.snapshot().positions_m.copy())
        readings.append(np.asarray(obs["R1"]["L1_physical"]["gain_db"]).copy())
    env.close()
    moved = np.abs(starts[0] - starts[1])
    assert 0 < moved.max() < 1.0  # 10 cm placement error per axis
    assert not np.allclose(readings[0], readings[1])
