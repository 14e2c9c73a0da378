"""`route_facts` (one compiled pass per (world, session) row) against a plain walk of every node's route."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_env.wrappers.rl_encode import _FAR, route_facts


def walk_facts(row: np.ndarray, src: int, dst: int) -> tuple[list[int], list[int], list[float]]:
    n = row.size
    chain = [-1] * n
    node, pos = src, 0
    while node != dst and chain[node] < 0:
        chain[node] = pos
        pos += 1
        if row[node] < 0:
            break
        node = int(row[node])
    join, hops = [_FAR] * n, [math.inf] * n
    for start in range(n):
        node, steps, seen = start, 0, set()
        first = None
        while True:
            if first is None and chain[node] >= 0:
                first = chain[node]
            if node == dst:
                hops[start] = float(steps)
                break
            if node in seen or row[node] < 0:
                break
            seen.add(node)
            node, steps = int(row[node]), steps + 1
        join[start] = _FAR if first is None else first
    return chain, join, hops


@pytest.mark.parametrize("seed", range(3))
def test_route_facts_equal_a_plain_walk_of_every_route(seed):
    rng = np.random.default_rng(seed)
    for _ in range(150):
        n, s_count, worlds = int(rng.integers(2, 12)), int(rng.integers(1, 4)), int(rng.integers(1, 3))
        src = rng.integers(0, n, s_count)
        dst = (src + rng.integers(1, n, s_count)) % n
        table = rng.integers(-1, n, (worlds, s_count, n))  # broken routes, loops, dead ends
        table[table == np.arange(n)] = -1
        table[:, np.arange(s_count), dst] = -1
        chain, join, hops = route_facts(table, src, dst)
        for w in range(worlds):
            for s in range(s_count):
                want = walk_facts(table[w, s], int(src[s]), int(dst[s]))
                assert chain[w, s].tolist() == want[0]
                assert join[w, s].tolist() == want[1]
                assert hops[w, s].tolist() == want[2]
