"""Single-path routing: next-hop tables, how to compute them, and how to read paths out of them.

A routing table is ``next_hop: (S, N) int``. ``next_hop[s, i]`` is the node that i hands session s's
traffic to, or ``NO_HOP`` (-1) when i has none. A destination's own entry is ignored, because the
destination absorbs its session's traffic. The route computations give it -1.

A route computation fills the table for *every* node, not only the nodes on the current path. A
node that holds stale traffic after a route change therefore still knows where to send it.
Tie-breaks are deterministic, so the same inputs always give the same table.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from swarm_env.errors import ActionError, SwarmEnvError, field_error
from swarm_env.network._checks import integral_array, node_indices, square_matrix

NO_HOP = -1

Path = list[int]
Link = tuple[int, int]


# --------------------------------------------------------------------------- validation


def validate_next_hop(
    next_hop: ArrayLike,
    num_sessions: int,
    num_nodes: int,
    field: str = "next_hop",
) -> np.ndarray:
    """Check a next-hop table that comes from an action, and return it as an int64 copy.

    The table must have shape (S, N) and hold whole numbers in -1..N-1, and no node may name itself.
    Any other error is an ``ActionError`` that names the entry, e.g. ``next_hop[1, 3]``.
    """
    arr = np.asarray(next_hop)
    if arr.shape != (num_sessions, num_nodes):
        raise field_error(
            f"{field}.shape", arr.shape, f"({num_sessions}, {num_nodes}) = (sessions, nodes)", ActionError
        )
    table = integral_array(arr, field, ActionError)
    if table.size and not (table.min() >= NO_HOP and table.max() < num_nodes):
        out_of_range = np.argwhere((table < NO_HOP) | (table >= num_nodes))
        s, i = (int(v) for v in out_of_range[0])
        allowed = f"-1 (no next hop) or a node index 0..{num_nodes - 1}"
        raise field_error(f"{field}[{s}, {i}]", int(table[s, i]), allowed, ActionError)
    self_loop = table == np.arange(num_nodes)[None, :]
    if self_loop.any():
        self_loops = np.argwhere(self_loop)
        s, i = (int(v) for v in self_loops[0])
        allowed = f"-1 or a node index 0..{num_nodes - 1} other than {i} itself"
        raise field_error(f"{field}[{s}, {i}]", int(table[s, i]), allowed, ActionError)
    return table


# --------------------------------------------------------------------------- route computation


def min_hop_routes(adjacency: ArrayLike, destinations: ArrayLike) -> np.ndarray:
    """Fewest-hop next hops toward each session's destination.

    ``adjacency[i, k]`` is true when i can reach k, and links may be one-way. The hop counts come
    from a breadth-first search out of each destination on the reversed graph. Among the neighbors
    one hop closer to the destination, a node takes the one with the lowest index. A node that
    cannot reach the destination gets -1.
    """
    adj = _adjacency(adjacency)
    n = adj.shape[0]
    dst = node_indices(destinations, n, "destinations")
    hops = _hop_distances(adj, dst)  # (S, N)
    closer = adj[None, :, :] & (hops[:, None, :] == hops[:, :, None] - 1)
    closer &= np.isfinite(hops)[:, :, None]
    return _lowest_index_choice(closer, dst)


def shortest_path_routes(cost: ArrayLike, destinations: ArrayLike) -> np.ndarray:
    """Least-cost next hops (Dijkstra) toward each session's destination.

    ``cost[i, k]`` is the cost of link i→k. It must be > 0, and inf (or NaN) means there is no link.
    Pass an (N, N) matrix shared by all sessions, or an (S, N, N) stack with one matrix per session,
    for example link prices. A node takes the lowest-index neighbor k that minimizes
    ``cost[i, k] + D[k]``, provided k is strictly closer (D[k] < D[i]). The table is therefore
    loop-free. A node that cannot reach the destination gets -1.
    """
    costs = np.asarray(cost, dtype=float)
    if costs.ndim == 2:
        n = _square(costs, "cost").shape[0]
    elif costs.ndim == 3 and costs.shape[1] == costs.shape[2]:
        n = costs.shape[1]
    else:
        raise field_error("cost.shape", costs.shape, "(N, N) or (S, N, N)", SwarmEnvError)
    dst = node_indices(destinations, n, "destinations")
    if costs.ndim == 3 and costs.shape[0] != dst.size:
        allowed = f"({dst.size}, {n}, {n}), one matrix per session"
        raise field_error("cost.shape", costs.shape, allowed, SwarmEnvError)
    costs = np.where(np.isnan(costs), np.inf, costs)
    off_diag = ~np.eye(n, dtype=bool)
    bad = np.isfinite(costs) & ~(costs > 0) & off_diag
    if bad.any():
        where = tuple(int(v) for v in np.argwhere(bad)[0])
        entry = f"cost[{', '.join(map(str, where))}]"
        raise field_error(entry, float(costs[where]), "> 0, or inf for no link", SwarmEnvError)
    costs = np.where(off_diag, costs, np.inf)

    next_hop = np.full((dst.size, n), NO_HOP, dtype=np.int64)
    for s in range(dst.size):
        c = costs if costs.ndim == 2 else costs[s]
        rows, cols = np.nonzero(np.isfinite(c))
        # reversed graph: an edge k -> i for every link i -> k, so distances are "to the destination"
        reversed_graph = csr_matrix((c[rows, cols], (cols, rows)), shape=(n, n))
        dist, pred = dijkstra(reversed_graph, directed=True, indices=int(dst[s]), return_predecessors=True)
        via = c + dist[None, :]  # via[i, k] = cost of going i -> k -> ... -> destination
        best = via.min(axis=1)
        cand = (via == best[:, None]) & np.isfinite(via) & (dist[None, :] < dist[:, None])
        has = cand.any(axis=1)
        row = np.where(has, cand.argmax(axis=1), NO_HOP)
        # Costs below floating-point resolution can leave no strictly closer tie. Dijkstra's own tree
        # edge is loop-free, so it serves as the fallback.
        fallback = ~has & np.isfinite(dist) & (pred >= 0)
        row[fallback] = pred[fallback]
        row[dst[s]] = NO_HOP
        next_hop[s] = row
    return next_hop


def widest_path_routes(capacity: ArrayLike, destinations: ArrayLike) -> np.ndarray:
    """Widest-path (maximum bottleneck) next hops toward each session's destination.

    ``capacity[i, k]`` is link i→k's rate (bit/s). A value of 0 means there is no link. The width W[i]
    of node i is the largest bottleneck of any path from i to the destination. A node only considers
    the hops that keep this width, i.e. the hops k with ``min(capacity[i, k], W[k]) == W[i]``. Among
    those it takes the fewest hops, then the lowest index. Every route in the table is a widest path,
    and the table is loop-free.
    """
    cap = _square(np.asarray(capacity, dtype=float), "capacity")
    n = cap.shape[0]
    bad = ~(np.isfinite(cap) & (cap >= 0))
    if bad.any():
        i, k = (int(v) for v in np.argwhere(bad)[0])
        raise field_error(f"capacity[{i}, {k}]", float(cap[i, k]), "a finite number >= 0 (0 = no link)")
    np.fill_diagonal(cap, 0.0)
    dst = node_indices(destinations, n, "destinations")
    s_idx = np.arange(dst.size)

    width = _widest_widths(cap, dst)

    via_width = np.minimum(cap[None, :, :], width[:, None, :])  # via_width[s, i, k]: width of i -> k -> ...
    keeps_width = (cap[None, :, :] > 0) & (via_width == width[:, :, None])
    keeps_width &= (width > 0)[:, :, None]
    keeps_width[s_idx, dst, :] = False
    hops = np.zeros((dst.size, n))
    for s in range(dst.size):  # fewest hops inside each session's width-keeping subgraph
        hops[s] = _hop_distances(keeps_width[s], dst[s : s + 1])[0]
    closer = keeps_width & (hops[:, None, :] == hops[:, :, None] - 1) & np.isfinite(hops)[:, :, None]
    return _lowest_index_choice(closer, dst)


# --------------------------------------------------------------------------- reading paths


def trace_path(next_hop_row: ArrayLike, source: int, destination: int) -> Path | None:
    """Follow one session's next hops from ``source``. Return the list of nodes from source to destination.

    Return None when the route is broken, i.e. it reaches -1 before the destination, or when it
    loops back to a node it has already visited.
    """
    row = np.asarray(next_hop_row)
    n = row.shape[0]
    path = [int(source)]
    seen = {int(source)}
    node = int(source)
    while node != destination:
        nxt = int(row[node])
        if nxt == NO_HOP or nxt in seen:
            return None
        if not 0 <= nxt < n:
            raise field_error(f"next_hop[{node}]", nxt, f"-1 or a node index 0..{n - 1}", ActionError)
        path.append(nxt)
        seen.add(nxt)
        node = nxt
    return path


def trace_session_paths(
    next_hop: ArrayLike, sources: ArrayLike, destinations: ArrayLike
) -> list[Path | None]:
    """``trace_path`` for every session. Entry s is None when session s has no working route."""
    table = np.asarray(next_hop)
    src, dst = _endpoints(table, sources, destinations)
    return [trace_path(table[s], int(src[s]), int(dst[s])) for s in range(src.size)]


def path_links(path: Path | None) -> list[Link]:
    """The links (i, k) of a path in order. A broken path (None) has no links."""
    if path is None:
        return []
    return list(itertools.pairwise(path))


def session_links(next_hop: ArrayLike, sources: ArrayLike, destinations: ArrayLike) -> list[list[Link]]:
    """The links of each session's active path; empty for a session whose route is broken or loops."""
    return [path_links(p) for p in trace_session_paths(next_hop, sources, destinations)]


def paths_next_hop(paths: Sequence[Sequence[int]], num_nodes: int) -> np.ndarray:
    """The (S, N) next-hop table (-1: none) that sends session s along ``paths[s]``."""
    table = np.full((len(paths), num_nodes), -1, dtype=np.int64)
    for s, path in enumerate(paths):
        for a, b in itertools.pairwise(path):
            table[s, a] = b
    return table


def hop_indices(next_hop: ArrayLike, sources: ArrayLike, destinations: ArrayLike) -> np.ndarray:
    """Each node's position on each session's path, as an (S, N) int array.

    The source has index 0 and the destination has the path's hop count. Nodes off the path get -1,
    and so does every node of a session whose route is broken. Link (path[h], path[h+1]) is hop h,
    which is also the hop index of its transmitter. The FDM channel plan uses h mod K.
    """
    table = np.asarray(next_hop)
    index = np.full(table.shape, -1, dtype=np.int64)
    for s, path in enumerate(trace_session_paths(table, sources, destinations)):
        if path is not None:
            index[s, path] = np.arange(len(path))
    return index


def on_path_mask(next_hop: ArrayLike, sources: ArrayLike, destinations: ArrayLike) -> np.ndarray:
    """An (S, N) bool array that is true where node i lies on session s's working path, endpoints included."""
    return hop_indices(next_hop, sources, destinations) >= 0


def routable_mask(next_hop: ArrayLike, destinations: ArrayLike) -> np.ndarray:
    """(S, N) bool: true where following the table from node i reaches session s's destination.

    The data plane forwards a node's queued traffic only where this is true. On a broken or looping
    route the traffic therefore waits instead of circling. All nodes are checked at once by pointer
    doubling: after 2^k ≥ N jumps, a node has either arrived or is stuck.
    """
    table = np.asarray(next_hop, dtype=np.int64)
    s_count, n = table.shape
    dst = node_indices(destinations, n, "destinations")
    if dst.size != s_count:
        raise field_error("destinations.shape", dst.shape, f"({s_count},), one per session")
    dead = n  # an extra absorbing state for "no next hop"
    succ = np.concatenate([np.where(table < 0, dead, table), np.full((s_count, 1), dead)], axis=1)
    succ[np.arange(s_count), dst] = dst
    # jump in the flat (S, N + 1) array: entry s·(N + 1) + i holds session s's successor of i
    flat = (succ + (np.arange(s_count) * (n + 1))[:, None]).ravel()
    for _ in range(max(1, math.ceil(math.log2(n + 1)))):
        flat = flat[flat]
    return (flat.reshape(s_count, n + 1)[:, :n] - (np.arange(s_count) * (n + 1))[:, None]) == dst[:, None]


# --------------------------------------------------------------------------- helpers


def _adjacency(adjacency: ArrayLike) -> np.ndarray:
    adj = np.asarray(adjacency)
    if adj.ndim != 2 or adj.shape[0] != adj.shape[1]:
        raise field_error("adjacency.shape", adj.shape, "a square (N, N) boolean matrix")
    adj = adj.astype(bool)  # copy
    np.fill_diagonal(adj, False)
    return adj


def _endpoints(
    table: np.ndarray, sources: ArrayLike, destinations: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    if table.ndim != 2:
        raise field_error("next_hop.shape", table.shape, "(S, N) = (sessions, nodes)")
    s_count, n = table.shape
    src = node_indices(sources, n, "sources")
    dst = node_indices(destinations, n, "destinations")
    for name, arr in (("sources", src), ("destinations", dst)):
        if arr.size != s_count:
            raise field_error(f"{name}.shape", arr.shape, f"({s_count},), one per session")
    return src, dst


def _square(arr: np.ndarray, field: str) -> np.ndarray:
    return square_matrix(arr, field)


def _hop_distances(adj: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Hop counts from every node to each destination (inf where unreachable): BFS on the reversed graph."""
    n = adj.shape[0]
    if dst.size == 0:
        return np.zeros((0, n))
    reversed_graph = csr_matrix(adj.T.astype(float))
    return np.atleast_2d(dijkstra(reversed_graph, directed=True, indices=dst, unweighted=True))


def _widest_widths(cap: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(S, N) bottleneck width from every node to each destination (0 where unreachable).

    This is a dense Dijkstra on the reversed graph, run for all sessions at once. Each round settles
    the widest node u that is not settled yet, then relaxes every i with a link i → u:
    W[i] ← max(W[i], min(cap[i, u], W[u])). It costs O(N²) per session. Only min and max are used,
    so the widths are exact.
    """
    s_count, n = dst.size, cap.shape[0]
    s_idx = np.arange(s_count)
    width = np.zeros((s_count, n))
    width[s_idx, dst] = np.inf
    settled = np.zeros((s_count, n), dtype=bool)
    for _ in range(n):
        candidate = np.where(settled, -1.0, width)
        u = candidate.argmax(axis=1)
        live = candidate[s_idx, u] > 0  # sessions that still have a reachable, unsettled node
        if not live.any():
            break
        settled[s_idx[live], u[live]] = True
        through_u = np.minimum(cap[:, u].T, width[s_idx, u][:, None])  # (S, N): width of i -> u -> ...
        width = np.where(settled | ~live[:, None], width, np.maximum(width, through_u))
    return width


def _lowest_index_choice(candidates: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """For each (s, i), the lowest k with ``candidates[s, i, k]``, or -1 if none; destinations get -1."""
    has = candidates.any(axis=2)
    table = np.where(has, candidates.argmax(axis=2), NO_HOP).astype(np.int64)
    table[np.arange(dst.size), dst] = NO_HOP
    return table
