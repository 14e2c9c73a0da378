"""The FDM channel plan: hand-worked cases and the no-shared-in-link guarantee on random routes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from swarm_env.network.channels import assign_sub_bands, guaranteed_sub_bands, in_link_conflicts

# nodes: 0 S1, 1 S2, 2 R1, 3 R2, 4 D1, 5 D2
SRC = np.array([0, 1])
DST = np.array([4, 5])


def _table(*paths: tuple[int, ...], n: int = 6) -> np.ndarray:
    table = np.full((len(paths), n), -1)
    for s, path in enumerate(paths):
        for a, b in itertools.pairwise(path):
            table[s, a] = b
    return table


def test_parallel_chains_alternate_by_hop_and_share_bands_across_sessions():
    table = _table((0, 2, 4), (1, 3, 5))
    band = assign_sub_bands(table, SRC, DST, 3)
    # hop 0 on band 0 for both sources (co-channel, different receivers), hop 1 on band 1
    assert band[[0, 1, 2, 3]].tolist() == [0, 0, 1, 1]
    assert in_link_conflicts(table, SRC, DST, band) == []


def test_two_in_links_of_one_relay_never_share_a_band():
    # both sources send to R1 at hop 0: the hop-index rule alone gives both band 0 (degenerate)
    table = _table((0, 2, 4), (1, 2, 5))
    band = assign_sub_bands(table, SRC, DST, 3)
    # R1 forwards on its hop-1 band (its receivers D1, D2 have no other in-link); session 2's source
    # must leave band 0 (S1's, into R1) and should leave band 1 (R1's own: S2 would hit D1 and D2)
    assert band[0] == 0 and band[2] == 1 and band[1] == 2
    assert in_link_conflicts(table, SRC, DST, band) == []
    assert in_link_conflicts(table, SRC, DST, np.array([0, 0, 1, 0, 0, 0])) == [(2, 0, 1)]


def test_pinned_links_keep_their_band_and_the_others_move():
    table = _table((0, 2, 4), (1, 2, 5))
    band = assign_sub_bands(table, SRC, DST, 3, pinned={(1, 2): 0})
    assert band[1] == 0 and band[0] == 1  # the pinned S2→R1 keeps 0; S1 moves although session 1 ranks first


def test_a_requested_band_replaces_the_rule_and_still_avoids_conflicts():
    table = _table((0, 2, 4), (1, 3, 5))
    band = assign_sub_bands(table, SRC, DST, 3, requested=np.array([2, -1, -1, -1, -1, -1]))
    assert band[0] == 2 and band[1] == 0


def test_two_hop_reuse_is_avoided_only_when_a_band_is_free():
    # chain S1 → R1 → R2 → D1 (hop bands 0, 1, 2) and S2 → R2 → D2 merging at R2: S2 must leave R1's
    # band 1 (hard, both into R2) and should leave R2's band 2 (soft) — band 0 is free of both
    table = _table((0, 2, 3, 4), (1, 3, 5))
    band = assign_sub_bands(table, SRC, DST, 3)
    assert band[[0, 2, 3]].tolist() == [0, 1, 2] and band[1] == 0
    # with two bands the hard rule wins and the soft one cannot be met
    band2 = assign_sub_bands(table, SRC, DST, 2)
    assert band2[2] != band2[1]
    # a requested band that only reuses two hops away is kept
    asked = assign_sub_bands(table, SRC, DST, 3, requested=np.array([-1, 2, -1, -1, -1, -1]))
    assert asked[1] == 2


def test_a_relay_two_hops_on_avoids_the_bands_it_would_hit_one_hop_away():
    # S1 → R1 → D1 and S2 → R1 → D1 → D2: S1 0, R1 1, S2 2 (hard off 0, soft off R1's 1). D1's base
    # band 2 is S2's: D1 sits one hop from R1, which receives S2 on band 2 — as would band 0 (S1's).
    # Band 1 only reuses R1's own band two hops from D2, the least harm of the three.
    table = _table((0, 2, 4), (1, 2, 4, 5))
    band = assign_sub_bands(table, SRC, DST, 3)
    assert band[[0, 2, 1]].tolist() == [0, 1, 2] and band[4] == 1


def test_a_source_avoids_the_band_of_the_relay_two_hops_downstream():
    # S1 → R1 → R2 → D1 (bands 0, 1, 2) and S2 → R1 → R2 → D1 → D2: S2 must leave band 0 (S1's, into
    # R1). On band 2 R2 — R1's next hop, one hop from R1 — would hit R1 while it receives S2; on band 1
    # S2 only hits R2 (which receives R1 on band 1) from two hops: band 1
    table = _table((0, 2, 3, 4), (1, 2, 3, 4, 5))
    band = assign_sub_bands(table, SRC, DST, 3)
    assert band[[0, 2, 3]].tolist() == [0, 1, 2] and band[1] == 1


def test_one_band_puts_everyone_on_it():
    table = _table((0, 2, 4), (1, 2, 5))
    assert assign_sub_bands(table, SRC, DST, 1).tolist() == [0] * 6


@pytest.mark.parametrize("sessions", [2, 3])
def test_random_routes_with_enough_bands_are_conflict_free(sessions):
    rng = np.random.default_rng(7)
    n = 9
    k = guaranteed_sub_bands(sessions)
    for _ in range(300):
        paths = []
        for _s in range(sessions):
            a, b = rng.choice(n, size=2, replace=False)
            middle = [int(x) for x in rng.permutation([x for x in range(n) if x not in (a, b)])[: rng.integers(0, 4)]]
            paths.append((int(a), *middle, int(b)))
        table = _table(*paths, n=n)
        src = np.array([p[0] for p in paths])
        dst = np.array([p[-1] for p in paths])
        band = assign_sub_bands(table, src, dst, k)
        assert band.min() >= 0 and band.max() < k
        assert in_link_conflicts(table, src, dst, band) == []
