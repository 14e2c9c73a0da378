"""Batched hop indices equal `hop_indices` per world (the independent reference: the single
world's node-by-node trace)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from swarm_env.batched.routing import hop_indices_batched
from swarm_env.errors import ActionError
from swarm_env.network.routing import hop_indices


@pytest.mark.parametrize("b,s,n", [(200, 2, 6), (64, 4, 12), (16, 3, 32)])
def test_batched_hop_indices_equal_the_single_trace(b, s, n):
    rng = np.random.default_rng(b + s + n)
    src = rng.choice(n, s)
    dst = np.array([rng.choice([v for v in range(n) if v != src[j]]) for j in range(s)])
    table = rng.integers(-1, n, (b, s, n))
    table = np.where(table == np.arange(n), -1, table)
    for k in range(b):  # most worlds also get a working path, so all three outcomes occur
        for j in range(s):
            if rng.random() < 0.6:
                path = [int(src[j]), *[int(v) for v in rng.permutation(n) if v not in (src[j], dst[j])][:3],
                        int(dst[j])]
                for a, c in itertools.pairwise(path):
                    table[k, j, a] = c
    table[:, np.arange(s), dst] = -1
    got = hop_indices_batched(table, src, dst)
    working = 0
    for k in range(b):
        ref = hop_indices(table[k], src, dst)
        np.testing.assert_array_equal(got[k], ref)
        working += int((ref.max(axis=1) > 0).sum())
    assert 0 < working < b * s  # both working and broken routes were traced


def test_batched_hop_indices_bad_table_names_the_entry():
    table = np.full((2, 1, 4), -1)
    table[1, 0, 2] = 2
    with pytest.raises(ActionError, match=r"next_hop\[1, 0, 2\]"):
        hop_indices_batched(table, [0], [3])
