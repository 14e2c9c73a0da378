"""The start-sensitivity study of the pure simulation (`pps_bridge.sensitivity`)."""

from __future__ import annotations

import numpy as np
import pytest

import swarm_env
from pps_bridge.errors import BridgeError
from pps_bridge.sensitivity import perturbed, sensitivity


def test_perturbation_moves_only_the_free_nodes_horizontally():
    base = swarm_env.scenarios.get("s5")
    moved = perturbed(base, 0.01, seed=3)
    for a, b in zip(base.nodes, moved.nodes, strict=True):
        d = np.subtract(b.position_m, a.position_m)
        assert d[2] == 0.0
        assert (np.abs(d[:2]).max() > 0) == a.movable


def test_zero_sigma_reproduces_the_run_and_bad_sigmas_are_named():
    rows = sensitivity("s5", "best_response", [0.0], draws=2, periods=4)
    assert rows[1]["ends_bps"] == [rows[0]["ends_bps"][0]] * 2 and rows[1]["leaves_at_period"] == [None, None]
    with pytest.raises(BridgeError, match="sigmas"):
        sensitivity("s5", "best_response", [-1.0], draws=1, periods=2)
