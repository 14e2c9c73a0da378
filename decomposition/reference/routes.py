"""Candidate routes for the "network" layer: k shortest loop-free paths per session, their product.

Single-path routing makes the route choice discrete, so the reference enumerates it (MATH.md §3.2):
per session the k fewest-hop loop-free paths (ties by path loss) of at most ``max_hops`` hops over the
radio-range graph, then the Cartesian product over sessions, capped. The result is exact only within
the candidate set. Operator-fixed next hops (``Directive.fixed_next_hop``) filter the candidates.
"""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np

from decomposition.directive import Directive
from decomposition.state import RANGE_SNR_DB, NetworkState
from swarm_env.network.routing import NO_HOP
from swarm_env.radio.range import in_radio_range
from swarm_env.scenario import Scenario
from swarm_env.units import dbm_to_w


def range_graph(state: NetworkState, p_max_w: np.ndarray) -> nx.DiGraph:
    """i → k where the SNR at full power reaches the env's range rule; weight = path loss in dB."""
    reach = in_radio_range(state.gain, p_max_w, state.noise_w, RANGE_SNR_DB)
    g = nx.DiGraph()
    g.add_nodes_from(range(len(p_max_w)))
    for i, k in zip(*np.nonzero(reach), strict=True):
        g.add_edge(int(i), int(k), loss_db=float(-10.0 * np.log10(state.gain[i, k])))
    return g


def _hop_then_loss(a: int, b: int, data: dict) -> float:
    return 1.0 + 1e-4 * data["loss_db"]


def session_paths(graph: nx.DiGraph, source: int, destination: int, k: int, max_hops: int,
                  allowed: dict[int, int], forwarders: set[int] | None = None) -> list[list[int]]:
    """The first k paths in (hops, total loss) order, ≤ max_hops hops, obeying fixed next hops."""
    if forwarders is not None:
        graph = graph.subgraph(forwarders | {source, destination})
    if not nx.has_path(graph, source, destination):
        return []
    # Yen's k-shortest loop-free paths with weight 1 + 1e-4·loss_dB: hops dominate (4 hops of < 150 dB
    # add < 0.06), loss breaks ties, so the enumeration runs in (hops, loss) order and can stop early.
    paths: list[list[int]] = []
    for path in nx.shortest_simple_paths(graph, source, destination, weight=_hop_then_loss):
        if len(path) - 1 > max_hops or len(paths) >= k:
            break
        if all(allowed.get(a, b) == b for a, b in itertools.pairwise(path)):
            paths.append(path)
    return paths


def candidate_next_hops(directive: Directive, scenario: Scenario, state: NetworkState, *, k: int = 10,
                        max_hops: int = 4, max_combinations: int = 400,
                        relays_only: bool = True) -> list[np.ndarray]:
    """(S, N) next-hop tables of the route combinations, (hops, loss) order per session.

    Inactive sessions keep their rows of the state's table. ``relays_only``: only nodes of role
    "relay" forward (the paper's model: x_AC + x_AD = 1, sources never relay for each other).
    """
    _, p_max_dbm = scenario.power_limits_dbm()
    graph = range_graph(state, dbm_to_w(p_max_dbm))
    src, dst = scenario.session_endpoints()
    allowed = {scenario.index_of(a): scenario.index_of(b) for a, b in directive.fixed_next_hop.items()}
    forwarders = {i for i, n in enumerate(scenario.nodes) if n.role == "relay"} if relays_only else None
    per_session = []
    for s in range(len(src)):
        if not state.session_active[s]:
            per_session.append([None])
            continue
        paths = session_paths(graph, int(src[s]), int(dst[s]), k, max_hops, allowed, forwarders)
        if not paths:
            raise ValueError(f"session {scenario.sessions[s].id!r} has no path of ≤ {max_hops} hops in radio range")
        per_session.append(paths)
    tables = []
    for combo in itertools.islice(itertools.product(*per_session), max_combinations):
        table = np.full((len(src), scenario.num_nodes), NO_HOP, dtype=np.int64)
        for s, path in enumerate(combo):
            if path is None:
                table[s] = state.next_hop[s]
                continue
            for a, b in itertools.pairwise(path):
                table[s, a] = b
        tables.append(table)
    return tables
