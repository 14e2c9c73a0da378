"""Variable and parameter detection (paper §II-C1): which symbol instance is what, at which node.

The NCP is symbolic over generic indices; a scenario gives the index sets (`IndexSets`), and
`classify` turns every indexed base into instances: an optimization variable (owning node, layer)
or a parameter (measured, fixed, a variable of an excluded layer, a held node's location, a
forced route, a node that never transmits).

Next-hop candidates of node i for session s: the nodes k within radio range of i (SNR at i's
full power, without interference, at least the environment's range rule of 12 dB and at least the
directive's min SINR, which no weaker link could ever meet) that are one hop closer to s's
destination (hop counts over the same range graph) and
that carry s on (relays, or s's destination itself; never s's source). Sources carry their own
sessions; relays carry any session. A node with exactly one candidate,
or named in the directive's ``fixed_next_hop``, has a fixed next hop: its x is a parameter.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from decomposition.directive import Directive
from decomposition.state import RANGE_SNR_DB, NetworkState
from decomposition.symbols import SYMBOLS
from swarm_env.network import trace_path
from swarm_env.radio.range import in_radio_range
from swarm_env.scenario import Scenario
from swarm_env.units import dbm_to_w


@dataclass(frozen=True)
class IndexSets:
    """The scenario's instances of the NCP's index sets (node indices in scenario order)."""

    node_ids: tuple[str, ...]
    roles: tuple[str, ...]
    session_ids: tuple[str, ...]
    sources: np.ndarray  # (S,)
    destinations: np.ndarray  # (S,)
    reach: np.ndarray  # (N, N) bool: k hears i
    hops: np.ndarray  # (S, N) hop counts to each destination (inf: unreachable)
    candidates: dict[int, dict[int, tuple[int, ...]]]  # node -> session -> candidate next hops
    fixed: dict[int, dict[int, int]]  # node -> session -> fixed next hop
    held: frozenset[int]
    movable: tuple[int, ...]
    transmitters: tuple[int, ...]
    links: tuple[tuple[int, int], ...]
    gain: np.ndarray = field(repr=False)
    noise_w: float = 0.0

    @classmethod
    def build(cls, directive: Directive, scenario: Scenario, state: NetworkState | None = None) -> IndexSets:
        state = NetworkState.from_scenario(scenario) if state is None else state
        n = scenario.num_nodes
        ids = scenario.node_ids
        index = {nid: a for a, nid in enumerate(ids)}
        src = np.array([index[se.source] for se in scenario.sessions], dtype=int)
        dst = np.array([index[se.destination] for se in scenario.sessions], dtype=int)
        _, p_max_dbm = scenario.power_limits_dbm()
        threshold_db = max(float(directive.constraint("min_sinr_db", default=RANGE_SNR_DB)), RANGE_SNR_DB)
        reach = in_radio_range(state.gain, dbm_to_w(p_max_dbm), state.noise_w, threshold_db)
        hops = np.atleast_2d(shortest_path(csr_matrix(reach.T.astype(float)), directed=True, indices=dst,
                                           unweighted=True))
        roles = tuple(nd.role for nd in scenario.nodes)
        forced = {index[a]: index[b] for a, b in directive.fixed_next_hop.items()}
        candidates: dict[int, dict[int, tuple[int, ...]]] = {}
        fixed: dict[int, dict[int, int]] = {}
        links: dict[tuple[int, int], None] = {}
        # one pass over the range graph's edges for all sessions at once: (S, E) "one hop closer"
        e_tx, e_rx = np.nonzero(reach)
        is_relay = np.array([rl == "relay" for rl in roles])
        carrier = is_relay[None, :] | (np.arange(n)[None, :] == src[:, None])  # (S, N)
        # any drone forwards what the network's routes give it: a node on a session's current route
        # (e.g. another session's source in a generated swarm) carries that session too
        for sess in range(len(src)):
            path = trace_path(state.next_hop[sess], int(src[sess]), int(dst[sess])) \
                if state.session_active[sess] else None
            if path is not None:
                carrier[sess, list(path[:-1])] = True
        carrier &= np.arange(n)[None, :] != dst[:, None]
        closer = (hops[:, e_rx] == hops[:, e_tx] - 1) & carrier[:, e_tx] & np.isfinite(hops[:, e_tx])
        # a next hop carries the session on (a relay) or is its destination; never its own source
        closer &= (carrier[:, e_rx] | (e_rx[None, :] == dst[:, None])) & (e_rx[None, :] != src[:, None])
        for a in forced:  # the operator's fixed next hop replaces the candidates
            closer[:, e_tx == a] = False
        sess_of, edge_of = np.nonzero(closer)
        tx_of, rx_of = e_tx[edge_of], e_rx[edge_of]
        order = np.lexsort((rx_of, sess_of, tx_of))  # by node, then session, then candidate
        tx_of, sess_of, rx_of = tx_of[order], sess_of[order], rx_of[order]
        starts = np.flatnonzero(np.r_[True, (tx_of[1:] != tx_of[:-1]) | (sess_of[1:] != sess_of[:-1])])
        bounds = np.r_[starts, len(tx_of)].tolist()
        rx_list, tx_start, sess_start = rx_of.tolist(), tx_of[starts].tolist(), sess_of[starts].tolist()
        for g, (a, sess) in enumerate(zip(tx_start, sess_start, strict=True)):
            candidates.setdefault(a, {})[sess] = tuple(rx_list[bounds[g]:bounds[g + 1]])
        for a, b in forced.items():
            for sess in range(len(src)):
                if carrier[sess, a]:
                    candidates.setdefault(a, {})[sess] = (b,)
        for a, per in candidates.items():
            for sess, cands in per.items():
                if len(cands) == 1:
                    fixed.setdefault(a, {})[sess] = cands[0]
                for b in cands:
                    links[(a, b)] = None
        held = frozenset(index[h] for h in directive.hold) | frozenset(
            a for a, nd in enumerate(scenario.nodes) if not nd.movable)
        movable = tuple(a for a in range(n) if a not in held) if directive.optimizes("motion") else ()
        transmitters = tuple(sorted(candidates))
        return cls(ids, roles, tuple(se.id for se in scenario.sessions), src, dst, reach, hops, candidates, fixed,
                   held, movable, transmitters, tuple(links), np.asarray(state.gain), float(state.noise_w))

    @property
    def num_nodes(self) -> int:
        return len(self.node_ids)

    @cached_property
    def transmitter_set(self) -> frozenset[int]:
        return frozenset(self.transmitters)

    @cached_property
    def index(self) -> dict[str, int]:
        return {nid: a for a, nid in enumerate(self.node_ids)}

    @cached_property
    def _choices(self) -> dict[int, tuple[int, ...]]:
        out: dict[int, tuple[int, ...]] = {}
        for a, per in self.candidates.items():
            chosen: set[int] = set()
            for sess, cands in per.items():
                if sess not in self.fixed.get(a, {}):
                    chosen.update(cands)
            out[a] = tuple(sorted(chosen))
        return out

    @cached_property
    def upstream(self) -> dict[int, tuple[int, ...]]:
        """node -> the transmitters of the links it receives."""
        out: dict[int, list[int]] = {}
        for a, b in self.links:
            out.setdefault(b, []).append(a)
        return {b: tuple(sorted(v)) for b, v in out.items()}

    @cached_property
    def own_sessions(self) -> dict[int, tuple[int, ...]]:
        out: dict[int, list[int]] = {}
        for sess, a in enumerate(self.sources):
            out.setdefault(int(a), []).append(sess)
        return {a: tuple(v) for a, v in out.items()}

    def routers(self) -> tuple[int, ...]:
        """Transmitters with a real choice of next hop for some session."""
        return tuple(a for a in self.transmitters if self._choices.get(a))

    def choice_links(self, node: int) -> tuple[int, ...]:
        """Next hops node chooses among (sessions without a fixed next hop), in index order."""
        return self._choices.get(node, ())

    def fixed_links(self, node: int) -> tuple[int, ...]:
        return tuple(sorted(set(self.fixed.get(node, {}).values())))

    def near_pairs(self) -> tuple[tuple[int, int], ...]:
        near = self.reach | self.reach.T
        return tuple((a, int(b)) for a in self.movable for b in np.flatnonzero(near[a]))

    def interferers(self, link: tuple[int, int]) -> tuple[int, ...]:
        """Transmitters other than the link's ends: the m with χ_ikm possibly > 0."""
        a, b = link
        return tuple(t for t in self.transmitters if t != a and t != b)


@dataclass(frozen=True)
class Instance:
    """One instance of an indexed symbol: a variable (owner, layer) or a parameter (kind, reason)."""

    name: str
    base: str
    index: tuple[str, ...]
    kind: str  # "variable" | "measured" | "fixed" | "excluded_layer" | "held" | "fixed_route" | "silent"
    owner: str | None
    layer: str | None
    keyword: str
    value: float | None = None

    @property
    def is_variable(self) -> bool:
        return self.kind == "variable"


def instance_name(base: str, index: tuple[str, ...]) -> str:
    return f"{base}[{','.join(index)}]"


def classify(directive: Directive, sets: IndexSets) -> tuple[dict[str, Instance], dict[str, Instance]]:
    """(variables, parameters) by instance name, e.g. ``variables["p[A]"]``, ``parameters["x[C,E]"]``."""
    ids = sets.node_ids
    variables: dict[str, Instance] = {}
    params: dict[str, Instance] = {}

    def put(base: str, index: tuple[str, ...], kind: str, owner: str | None, value: float | None = None) -> None:
        info = SYMBOLS[base]
        inst = Instance(instance_name(base, index), base, index, kind, owner,
                        info.layer, info.keyword, value)
        (variables if kind == "variable" else params)[inst.name] = inst

    tx = set(sets.transmitters)
    for a, nid in enumerate(ids):
        if a not in tx:
            put("p", (nid,), "silent", nid, 0.0)
        else:
            put("p", (nid,), "variable" if directive.optimizes("physical") else "excluded_layer", nid)
        if a in sets.held:
            put("pi", (nid,), "held", nid)
        else:
            put("pi", (nid,), "variable" if directive.optimizes("motion") else "excluded_layer", nid)
    choice = {a: set(sets.choice_links(a)) for a in sets.transmitters}
    for a, b in sets.links:
        index = (ids[a], ids[b])
        if b in choice[a]:
            put("x", index, "variable" if directive.optimizes("network") else "excluded_layer", ids[a])
        else:
            put("x", index, "fixed_route", ids[a], 1.0)
    for sess, sid in enumerate(sets.session_ids):
        owner = ids[int(sets.sources[sess])]
        put("r", (sid,), "variable" if directive.optimizes("transport") else "excluded_layer", owner)
    for base in ("N", "gamma", "W", "Gamma"):
        put(base, (), SYMBOLS[base].kind, None)
    for a, b in sets.links:
        put("G", (ids[a], ids[b]), "measured", ids[b], float(sets.gain[a, b]))
        for mm in sets.interferers((a, b)):
            name = instance_name("G", (ids[mm], ids[b]))
            if name not in params:
                put("G", (ids[mm], ids[b]), "measured", ids[b], float(sets.gain[mm, b]))
    return variables, params
