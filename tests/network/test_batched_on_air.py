"""The batched FDM on-air set equals the single world's rule worked out from traced paths (the
independent reference, written as `World._with_traffic` reads)."""

from __future__ import annotations

import numpy as np
from test_batched_flow import _random_worlds

from swarm_env.batched.on_air import fdm_on_air_batched
from swarm_env.batched.routing import hop_indices_batched
from swarm_env.network.routing import trace_session_paths


def _reference(table, src, dst, active, queues, failed):
    n = table.shape[1]
    on = np.zeros(n, dtype=bool)
    backlog = np.zeros(n, dtype=bool)
    for s, path in enumerate(trace_session_paths(table, src, dst)):
        if path:
            members = np.array(path[:-1])
            if active[s]:
                on[members] = True
            backlog[members[queues[s, members] > 0]] = True
    return np.where((on | backlog) & ~failed, 1.0, 0.0)


def test_fdm_on_air_equals_the_single_rule_per_world():
    rng = np.random.default_rng(12)
    b, s, n = 64, 3, 9
    queues, table, _, _, src, dst, active, _, _ = _random_worlds(rng, b, s, n)
    failed = rng.random((b, n)) < 0.1
    got = fdm_on_air_batched(hop_indices_batched(table, src, dst), dst, active, queues, failed)
    for k in range(b):
        np.testing.assert_array_equal(got[k], _reference(table[k], src, dst, active[k], queues[k], failed[k]))
    assert 0 < got.sum() < got.size
