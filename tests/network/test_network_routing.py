"""Routing tables: expected tables worked out by hand on small graphs; networkx as an independent oracle."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_env.errors import ActionError, SwarmEnvError
from swarm_env.network.routing import (
    hop_indices,
    min_hop_routes,
    on_path_mask,
    path_links,
    routable_mask,
    session_links,
    shortest_path_routes,
    trace_path,
    trace_session_paths,
    validate_next_hop,
    widest_path_routes,
)

# The paper's toy: sources A and B, relays C and D, sink E.
A, B, C, D, E = range(5)
TOY_LINKS = [(A, C), (A, D), (B, C), (B, D), (C, E), (D, E)]


def toy_adjacency(links=TOY_LINKS, n=5) -> np.ndarray:
    adj = np.zeros((n, n), dtype=bool)
    for i, k in links:
        adj[i, k] = adj[k, i] = True
    return adj


# --------------------------------------------------------------------------- min-hop


def test_min_hop_on_the_toy_graph_breaks_ties_by_lowest_index():
    # A and B each reach E in 2 hops via C or via D; the tie goes to C (index 2 < 3).
    # C and D are one hop from E; E is the destination.
    table = min_hop_routes(toy_adjacency(), [E, E])
    expected = [C, C, E, E, -1]
    assert table.tolist() == [expected, expected]
    assert table.dtype == np.int64


def test_min_hop_follows_link_direction():
    # Remove only C -> E (E -> C stays). Then C must go back through a source:
    # C -> A -> D -> E and C -> B -> D -> E are both 3 hops; the tie goes to A.
    adj = toy_adjacency()
    adj[C, E] = False
    table = min_hop_routes(adj, [E])
    assert table.tolist() == [[D, D, A, E, -1]]
    assert trace_path(table[0], C, E) == [C, A, D, E]


def test_min_hop_unreachable_nodes_get_no_next_hop():
    adj = toy_adjacency(n=6)  # node 5 is isolated
    table = min_hop_routes(adj, [E, 5])
    assert table[0].tolist() == [C, C, E, E, -1, -1]
    assert table[1].tolist() == [-1] * 6


def test_min_hop_routes_toward_a_relay_destination():
    # Destination C: A, B, E are its neighbors; D is two hops away (via A, the lowest index).
    assert min_hop_routes(toy_adjacency(), [C]).tolist() == [[C, C, -1, A, C]]


# --------------------------------------------------------------------------- least cost


def test_shortest_path_prefers_cheaper_relay():
    # A -> C costs 5, everything else costs 1: A goes via D (1 + 1 = 2 < 5 + 1).
    cost = np.where(toy_adjacency(), 1.0, np.inf)
    cost[A, C] = 5.0
    table = shortest_path_routes(cost, [E, E])
    assert table.tolist() == [[D, C, E, E, -1]] * 2


def test_shortest_path_equal_costs_break_ties_by_lowest_index():
    cost = np.where(toy_adjacency(), 1.0, np.inf)
    assert shortest_path_routes(cost, [E]).tolist() == [[C, C, E, E, -1]]


def test_shortest_path_per_session_costs():
    # Session 0 prices C's link to E high, session 1 prices D's.
    base = np.where(toy_adjacency(), 1.0, np.inf)
    c0, c1 = base.copy(), base.copy()
    c0[C, E] = 10.0
    c1[D, E] = 10.0
    table = shortest_path_routes(np.stack([c0, c1]), [E, E])
    assert trace_path(table[0], A, E) == [A, D, E]
    assert trace_path(table[1], B, E) == [B, C, E]


def test_shortest_path_two_hops_beat_one_expensive_hop():
    # 0 -> 2 directly costs 3; 0 -> 1 -> 2 costs 1 + 1.5 = 2.5.
    cost = np.full((3, 3), np.inf)
    cost[0, 2], cost[0, 1], cost[1, 2] = 3.0, 1.0, 1.5
    assert shortest_path_routes(cost, [2]).tolist() == [[1, 2, -1]]


@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_shortest_path_rejects_nonpositive_costs(bad):
    cost = np.where(toy_adjacency(), 1.0, np.inf)
    cost[A, C] = bad
    with pytest.raises(SwarmEnvError, match=r"cost\[0, 2\]"):
        shortest_path_routes(cost, [E])


# --------------------------------------------------------------------------- widest


def test_widest_path_avoids_the_narrow_link():
    # C -> E is narrow (50); every other link carries 100.
    # Widths to E: D 100, C 100 (C -> A -> D -> E, since C -> E gives only 50), A 100, B 100.
    # A: via D (width 100, 2 hops) rather than via C (width 100, but 4 hops).
    # B: same, via D. C: its only width-100 hops are A and B (both 2 hops from E) -> A.
    cap = np.where(toy_adjacency(), 100.0, 0.0)
    cap[C, E] = 50.0
    table = widest_path_routes(cap, [E])
    assert table.tolist() == [[D, D, A, E, -1]]
    assert trace_path(table[0], C, E) == [C, A, D, E]


def test_widest_path_equal_widths_prefer_fewer_hops():
    # 0 -> 3 directly at 80; 0 -> 1 -> 2 -> 3 at 80 too: equal widths, so take the direct link.
    cap = np.zeros((4, 4))
    cap[0, 3] = 80.0
    cap[0, 1] = cap[1, 2] = cap[2, 3] = 80.0
    cap[1, 0] = 70.0
    table = widest_path_routes(cap, [3])
    assert table[0, 0] == 3
    # 1 reaches 3 via 2 at width 80 (1 -> 0 -> 3 would give only 70)
    assert table[0, 1] == 2
    # with 1 -> 0 at 80 as well, both hops of 1 keep width 80 and are 2 hops long: the lower index wins
    cap[1, 0] = 80.0
    assert widest_path_routes(cap, [3])[0, 1] == 0


# --------------------------------------------------------------------------- tracing


def test_trace_path_good_broken_and_looping():
    #               0  1  2  3  4
    good = np.array([1, 2, 4, -1, -1])
    assert trace_path(good, 0, 4) == [0, 1, 2, 4]
    broken = np.array([1, -1, 4, -1, -1])  # 1 has no next hop before the destination
    assert trace_path(broken, 0, 4) is None
    two_loop = np.array([1, 0, 4, -1, -1])  # 0 -> 1 -> 0
    assert trace_path(two_loop, 0, 4) is None
    long_loop = np.array([1, 2, 3, 1, -1])  # 0 -> 1 -> 2 -> 3 -> 1
    assert trace_path(long_loop, 0, 4) is None
    # a node past the destination does not matter: the destination absorbs
    assert trace_path(np.array([4, -1, -1, -1, 0]), 0, 4) == [0, 4]


def test_session_paths_links_and_hop_indices_on_the_toy():
    table = np.array(
        [
            [D, -1, E, E, -1],  # session 0: A -> D -> E
            [-1, C, A, -1, -1],  # session 1: B -> C -> A -> (no hop): broken
        ]
    )
    paths = trace_session_paths(table, [A, B], [E, E])
    assert paths == [[A, D, E], None]
    assert path_links(paths[0]) == [(A, D), (D, E)]
    assert session_links(table, [A, B], [E, E]) == [[(A, D), (D, E)], []]
    hops = hop_indices(table, [A, B], [E, E])
    assert hops.tolist() == [[0, -1, -1, 1, 2], [-1] * 5]
    assert on_path_mask(table, [A, B], [E, E]).tolist() == [
        [True, False, False, True, True],
        [False] * 5,
    ]


def test_hop_index_mod_k_gives_orthogonal_consecutive_hops():
    # a 4-hop chain 0 -> 1 -> 2 -> 3 -> 4 with K = 2 channels: hops use channels 0, 1, 0, 1
    table = np.array([[1, 2, 3, 4, -1]])
    hops = hop_indices(table, [0], [4])[0]
    assert hops.tolist() == [0, 1, 2, 3, 4]
    transmitters = hops[:4]
    assert (transmitters % 2).tolist() == [0, 1, 0, 1]


def test_routable_mask_marks_nodes_whose_table_route_reaches_the_destination():
    #   0 -> 1 -> 2 -> 5 (destination); 3 <-> 4 loop; 6 -> 3 runs into the loop; 7 has no hop
    table = np.array([[1, 2, 5, 4, 3, -1, 3, -1]])
    mask = routable_mask(table, [5])
    assert mask.tolist() == [[True, True, True, False, False, True, False, False]]


# --------------------------------------------------------------------------- validation


def test_validate_accepts_whole_number_floats_and_returns_int64():
    table = validate_next_hop(np.array([[2.0, -1.0, 0.0]]), 1, 3)
    assert table.dtype == np.int64
    assert table.tolist() == [[2, -1, 0]]


@pytest.mark.parametrize(
    ("table", "field", "allowed"),
    [
        (np.zeros((2, 4), dtype=int), r"next_hop\.shape", r"\(1, 5\)"),
        (np.array([[2, 2, 4, 5, -1]]), r"next_hop\[0, 3\]", r"-1 \(no next hop\) or a node index 0\.\.4"),
        (np.array([[2, -2, 4, 4, -1]]), r"next_hop\[0, 1\]", r"0\.\.4"),
        (np.array([[2, 2, 2, 4, -1]]), r"next_hop\[0, 2\]", r"other than 2 itself"),
        (np.array([[2.5, 2, 4, 4, -1]]), r"next_hop\[0, 0\]", r"whole numbers"),
        (np.array([[True, False, True, True, False]]), r"next_hop\.dtype", r"integer"),
    ],
)
def test_validate_rejects_bad_tables_naming_the_entry(table, field, allowed):
    with pytest.raises(ActionError, match=field) as err:
        validate_next_hop(table, 1, 5)
    assert err.match(allowed)


def test_validate_uses_the_given_field_name():
    with pytest.raises(ActionError, match=r"agent_3\.next_hop\[0, 1\]"):
        validate_next_hop([[1, 1]], 1, 2, field="agent_3.next_hop")  # node 1 names itself


# --------------------------------------------------------------------------- random graphs vs networkx


@st.composite
def random_digraph(draw):
    n = draw(st.integers(2, 9))
    bits = draw(st.lists(st.booleans(), min_size=n * n, max_size=n * n))
    adj = np.array(bits, dtype=bool).reshape(n, n)
    np.fill_diagonal(adj, False)
    weights = draw(
        st.lists(st.floats(0.5, 10.0, allow_nan=False), min_size=n * n, max_size=n * n)
    )
    w = np.array(weights).reshape(n, n)
    dst = draw(st.integers(0, n - 1))
    return adj, w, dst


def _nx_graph(adj: np.ndarray, w: np.ndarray) -> nx.DiGraph:
    g = nx.DiGraph()
    g.add_nodes_from(range(adj.shape[0]))
    for i, k in zip(*np.nonzero(adj), strict=True):
        g.add_edge(int(i), int(k), weight=float(w[i, k]))
    return g


@settings(max_examples=60, deadline=None)
@given(random_digraph())
def test_routes_match_networkx_lengths_and_are_loop_free(case):
    adj, w, dst = case
    g = _nx_graph(adj, w)
    n = adj.shape[0]
    hops_tbl = min_hop_routes(adj, [dst])[0]
    cost_tbl = shortest_path_routes(np.where(adj, w, np.inf), [dst])[0]
    cap = np.where(adj, w, 0.0)
    wide_tbl = widest_path_routes(cap, [dst])[0]
    for i in range(n):
        reachable = nx.has_path(g, i, dst)
        for tbl in (hops_tbl, cost_tbl, wide_tbl):
            path = trace_path(tbl, i, dst)
            assert (path is not None) == reachable
            if path is not None and i != dst:
                assert all(adj[a, b] for a, b in path_links(path))
        if not reachable or i == dst:
            continue
        assert len(trace_path(hops_tbl, i, dst)) - 1 == nx.shortest_path_length(g, i, dst)
        cost_path = trace_path(cost_tbl, i, dst)
        assert sum(w[a, b] for a, b in path_links(cost_path)) == pytest.approx(
            nx.shortest_path_length(g, i, dst, weight="weight"), rel=1e-12
        )
        # widest width by brute force: the largest threshold at which i still reaches dst
        best = max(
            c
            for c in np.unique(cap[cap > 0])
            if nx.has_path(_nx_graph(cap >= c, w), i, dst)
        )
        wide_path = trace_path(wide_tbl, i, dst)
        assert min(cap[a, b] for a, b in path_links(wide_path)) == best
