"""`python -m swarm_env.benchmark --large` on a small swarm: it runs both NLOS backends and prints every
line (no timings are checked), and the generated swarm's obstacle and all-flying options."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env import benchmark
from swarm_env.errors import ScenarioError
from swarm_env.radio import ChannelParams, RadioModel
from swarm_env.scenarios import swarm


def test_large_benchmark_prints_both_backends_the_exactness_and_the_peak_rss(capsys):
    benchmark.main(["--large", "--large-drones", "30", "--large-obstacles", "4", "--periods", "1"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("Large swarm: 30 drones, all moving, 4 obstacles")
    assert "exact slab NLOS (now)" in lines[1] and "of which NLOS" in lines[1]
    assert "target" not in lines[1]  # the 50 ms target is for 1 000 drones and 20 obstacles only
    assert "pybullet NLOS (before)" in lines[2]
    assert "NLOS of all 435 pairs from scratch" in lines[3]
    assert "from the reference slab method: slab 0," in lines[4]  # the exact test is the reference's
    assert lines[5].startswith("  peak RSS:") and lines[5].count("MiB") == 2


def test_generated_swarm_with_obstacles_and_every_node_flying():
    plain = swarm(64)
    boxed = swarm(64, num_obstacles=6, hold_endpoints=False)
    assert [n.position_m for n in boxed.nodes] == [n.position_m for n in plain.nodes]  # the same nodes
    assert any(n.hold for n in plain.nodes) and not any(n.hold for n in boxed.nodes)
    assert len(boxed.obstacles) == 6 and not plain.obstacles
    lo, hi, _ = boxed.obstacle_arrays()
    assert np.all(lo[:, 2] == 0.0) and np.all((hi[:, 2] >= 5.0) & (hi[:, 2] <= 20.0))  # standing on the ground
    assert np.all(lo[:, :2] >= 0.0) and np.all(hi[:, :2] <= boxed.bounds.max_m[0])
    assert swarm(64, num_obstacles=6, hold_endpoints=False).to_dict() == boxed.to_dict()  # seeded
    with pytest.raises(ScenarioError, match="num_obstacles"):
        swarm(16, num_obstacles=-1)


def test_radio_model_keeps_the_pybullet_backend_for_comparisons():
    lo, hi = np.array([[4.0, -1.0, -1.0]]), np.array([[6.0, 1.0, 1.0]])
    positions = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 5.0, 0.0]])
    gains = []
    for nlos in ("slab", "pybullet"):
        with RadioModel(ChannelParams(), lo, hi, np.array([np.nan]), nlos=nlos) as model:
            model.reset(3, np.random.default_rng(0))
            gains.append(model.gain(positions))
            assert model.rays_cast > 0
    np.testing.assert_array_equal(gains[0], gains[1])  # far from any face, the two agree exactly
    with pytest.raises(ValueError, match="nlos"):
        RadioModel(ChannelParams(), lo, hi, np.array([np.nan]), nlos="rays")
