"""The batched sub-band plan equals `scenario_sub_bands` per world (the independent reference)."""

from __future__ import annotations

import numpy as np
import pytest

import swarm_env
from swarm_env.batched.channels import BatchedSubBands
from swarm_env.errors import ActionError, SwarmEnvError
from swarm_env.network import min_hop_routes
from swarm_env.network.channels import scenario_sub_bands


@pytest.mark.parametrize("name", ["s3_fdm", "s5_fdm", "s3"])
def test_batched_sub_bands_equal_the_single_plan_and_repeat_tables_hit_the_cache(name):
    sc = swarm_env.scenarios.get(name)
    b, n, s = 16, sc.num_nodes, len(sc.sessions)
    rng = np.random.default_rng(2)
    _, dst = sc.session_endpoints()
    adjacency = ~np.eye(n, dtype=bool)
    base = min_hop_routes(adjacency & (rng.random((n, n)) < 0.6), dst)
    plan = BatchedSubBands(sc, b)
    for _ in range(4):
        table = np.repeat(base[None], b, axis=0)
        change = rng.random(b) < 0.5  # half the worlds re-route one node of one session
        for k in np.flatnonzero(change):
            j, i = rng.integers(0, s), rng.integers(0, n)
            table[k, j, i] = rng.choice([v for v in range(-1, n) if v != i])
        table[:, np.arange(s), dst] = -1
        wish = np.where(rng.random((b, n)) < 0.2, rng.integers(0, sc.channel.num_channels, (b, n)), -1)
        got = plan(table, wish)
        for k in range(b):
            np.testing.assert_array_equal(got[k], scenario_sub_bands(sc, table[k], wish[k]))
    assert plan.hits > 0 and plan.misses > 0


def test_batched_sub_bands_bad_input_names_the_field():
    sc = swarm_env.scenarios.get("s3_fdm")
    with pytest.raises(SwarmEnvError, match="num_worlds"):
        BatchedSubBands(sc, 0)
    plan = BatchedSubBands(sc, 2)
    with pytest.raises(ActionError, match=r"next_hop\.shape"):
        plan(np.zeros((3, len(sc.sessions), sc.num_nodes), int))
