"""The compiled control program: NCP, detection, coupling graph, decomposition, template, node programs.

A `ControlProgram` holds the symbolic work of one directive (node-independent, done once) and a
scenario's index sets (numpy, built once). Everything per node or per pair — variable instances,
the coupling graph, per-node sympy sub-problems — is computed lazily on first access, so
``compile + instantiate_all`` touches only what a node needs to run.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
import sympy as sp

from decomposition import symbols as sym
from decomposition.coupling import coupling_graph, draw_coupling_graph
from decomposition.decompose import Decomposition, symbolic_signature
from decomposition.detection import IndexSets, Instance, classify
from decomposition.directive import Directive
from decomposition.ncp import NCP
from decomposition.roles import NodeRole
from decomposition.state import NetworkState
from decomposition.template import ProgramBody, RoleShape, program_body, render, specialize_expr
from swarm_env.scenario import Scenario

# printed bodies by (directive, role shape, bases): the text depends on nothing else
_BODIES: dict[tuple[tuple, RoleShape | None, tuple[str, ...]], ProgramBody] = {}
_LAYER_BASE = {"physical": "p", "network": "x", "motion": "pi", "transport": "r"}


@dataclass(frozen=True)
class MessageSpec:
    """One message type the node programs exchange (which keyword, who sends it, to whom, why)."""

    keyword: str
    sender: str
    receivers: str
    carries: str


MESSAGE_SPECS = {
    "MSG.lambda": MessageSpec("MSG.lambda", "receiver k of link (i, k)", "transmitter i and the nodes interfering at k",
                              "λ_ik, the price of θ_ik >= 0, after k's dual update"),
    "MSG.mu": MessageSpec("MSG.mu", "receiver k of link (i, k)", "transmitter i, the interferers at k and the "
                          "sources of the sessions on (i, k)", "μ_ik, the price of the capacity of (i, k)"),
    "MSG.intf": MessageSpec("MSG.intf", "receiver k of link (i, k)", "transmitter i",
                            "interference measured at k on (i, k): ∂θ_ik/∂x_ik = −γ(N + I_k)"),
    "MSG.intf_grad": MessageSpec("MSG.intf_grad", "receiver k", "transmitters to k",
                                 "Σ_m χ p_m ∇_{π_k} G_mk, for the motion block of the receiver"),
    "MSG.power": MessageSpec("MSG.power", "transmitter j", "its receivers and neighbors",
                             "current transmit power p_j (receivers' dual update and motion blocks)"),
    "MSG.route": MessageSpec("MSG.route", "transmitter j", "its candidate receivers",
                             "current next-hop indicators x_jk (receivers' dual update)"),
    "MSG.location": MessageSpec("MSG.location", "node j in range", "nodes within radio range",
                                "current location π_j (gain gradients, separation)"),
}


@dataclass(frozen=True)
class NodeProgram:
    """The template specialized for one node's role: text, `NodeRole`, and the solver that runs it."""

    node_id: str
    role: NodeRole
    text: str
    shape: RoleShape
    messages_in: Mapping[str, tuple[str, ...]]  # keyword -> the nodes it comes from
    messages_out: Mapping[str, tuple[str, ...]]  # keyword -> the nodes it goes to
    program: ControlProgram = field(repr=False, compare=False)

    @property
    def directive(self) -> Directive:
        return self.program.directive

    @property
    def scenario(self) -> Scenario:
        return self.program.scenario

    @property
    def variables(self) -> tuple[str, ...]:
        """The instance names this node optimizes, e.g. ('p[A]', 'x[A,C]', 'x[A,D]')."""
        return tuple(v.name for v in self.program.variables_of(self.node_id))

    def solver(self, **options: Any):
        """The numerical solver of this program (``decomposition.solvers.make_node_solver``)."""
        try:
            from decomposition.solvers import make_node_solver
        except ImportError as exc:
            raise ImportError("decomposition.solvers is not available: the node programs' numerical solvers "
                              f"(make_node_solver) could not be imported ({exc})") from exc
        return make_node_solver(self, self.role, self.scenario, **options)


def _sessions(names: list[str]) -> str:
    return ("session " if len(names) == 1 else "sessions ") + ", ".join(names)


class _LazySubproblems(Mapping[str, sp.Expr]):
    """node id -> the node's sympy sub-problem, built on first access."""

    def __init__(self, program: ControlProgram) -> None:
        self._program = program
        self._cache: dict[str, sp.Expr] = {}

    def __getitem__(self, node_id: str) -> sp.Expr:
        if node_id not in self._cache:
            prog = self._program
            a = prog.sets.index[node_id]
            generic = specialize_expr(prog.decomposition.subproblem, prog.shape_of(a))
            self._cache[node_id] = generic.xreplace({sym.i: sp.Integer(a)})
        return self._cache[node_id]

    def __iter__(self) -> Iterator[str]:
        return iter(self._program.scenario.node_ids)

    def __len__(self) -> int:
        return self._program.scenario.num_nodes


class ControlProgram:
    """What `compile_directive` returns; see the module docstring."""

    def __init__(self, directive: Directive, scenario: Scenario, ncp: NCP, decomposition: Decomposition,
                 sets: IndexSets, state: NetworkState | None = None) -> None:
        self.directive = directive
        self.state = state
        self.scenario = scenario
        self.ncp = ncp
        self.decomposition = decomposition
        self.sets = sets
        self.bases = tuple(_LAYER_BASE[la] for la in ("physical", "network", "motion", "transport")
                           if directive.optimizes(la))
        self.subproblems: Mapping[str, sp.Expr] = _LazySubproblems(self)

    # --- detection ------------------------------------------------------------------------------
    @cached_property
    def _classified(self) -> tuple[dict[str, Instance], dict[str, Instance]]:
        return classify(self.directive, self.sets)

    @property
    def variables(self) -> dict[str, Instance]:
        """Variable instances by name (``"p[A]"``, ``"x[A,C]"``, ``"pi[C]"``, ``"r[A-E]"``)."""
        return self._classified[0]

    @property
    def parameters(self) -> dict[str, Instance]:
        """Parameter instances by name, with their kind (measured, fixed, held, excluded_layer, ...)."""
        return self._classified[1]

    def variables_of(self, node_id: str) -> list[Instance]:
        return [v for v in self.variables.values() if v.owner == node_id]

    # --- coupling graph -------------------------------------------------------------------------
    @cached_property
    def coupling_graph(self) -> nx.Graph:
        return coupling_graph(self.ncp, self.sets, self.variables)

    def draw_coupling_graph(self, path: str | Path) -> Path:
        title = (f"Layered coupling graph — {self.scenario.name}, {self.ncp.template} "
                 f"({', '.join(self.directive.layers)})")
        return draw_coupling_graph(self.coupling_graph, path, title)

    # --- decomposition and template -------------------------------------------------------------
    @property
    def messages(self) -> tuple[MessageSpec, ...]:
        """The message types the node programs exchange with their neighbors."""
        return tuple(MESSAGE_SPECS[kw] for kw in self._body(None).messages_in if kw in MESSAGE_SPECS)

    def _body(self, shape: RoleShape | None) -> ProgramBody:
        key = (self._directive_key, shape, self.bases)
        if key not in _BODIES:
            _BODIES[key] = program_body(self.decomposition, shape, self.bases)
        return _BODIES[key]

    @cached_property
    def template(self) -> str:
        d = self.directive
        header = [
            "# SwarmControl node program: TEMPLATE (node-independent; every node instantiates it for its role)",
            f"# objective: {d.objective}   layers: {', '.join(d.layers)}   protocols: "
            + ", ".join(f"{k}={v}" for k, v in d.protocols.items()),
            f"# sub-problem: {self.ncp.sense} own objective − Γ_i (linearized, priced coupling) + τ/2‖v_i − v_i^t‖²",
        ]
        body = self._body(None)
        receive = [f"  {kw}   from the {MESSAGE_SPECS[kw].sender}: {MESSAGE_SPECS[kw].carries}"
                   for kw in body.messages_in if kw in MESSAGE_SPECS]
        send = [f"  {kw}   to {MESSAGE_SPECS[kw].receivers} (when this node is the {MESSAGE_SPECS[kw].sender})"
                for kw in body.messages_in if kw in MESSAGE_SPECS]
        return render(header, body, receive, send)

    def shape_of(self, a: int) -> RoleShape:
        sets = self.sets
        return RoleShape(
            optimizes_power=self.directive.optimizes("physical") and a in sets.transmitter_set,
            optimizes_location=a in self._movable,
            chooses_route=self.directive.optimizes("network") and bool(sets.choice_links(a)),
            receives_links=a in self._receivers,
            optimizes_rate=self.directive.optimizes("transport") and bool(self._own_sessions(a)),
        )

    def _own_sessions(self, a: int) -> tuple[int, ...]:
        return self.sets.own_sessions.get(a, ())

    @cached_property
    def _directive_key(self) -> tuple:
        return symbolic_signature(self.directive)

    @cached_property
    def _movable(self) -> frozenset[int]:
        return frozenset(self.sets.movable)

    @cached_property
    def _receivers(self) -> frozenset[int]:
        return frozenset(self.sets.upstream)

    def role_of(self, node_id: str) -> NodeRole:
        sets = self.sets
        a = sets.index[node_id]
        shape = self.shape_of(a)
        fixed = dict(sets.fixed.get(a, {}))
        choices = {s: c for s, c in sets.candidates.get(a, {}).items() if s not in fixed}
        if not self.directive.optimizes("network"):  # routes are parameters: keep the first candidate
            fixed.update({s: c[0] for s, c in choices.items()})
            choices = {}
        return NodeRole(node_id, a, sets.roles[a], optimizes_power=shape.optimizes_power,
                        optimizes_location=shape.optimizes_location,
                        optimizes_rate=self._own_sessions(a) if shape.optimizes_rate else (),
                        next_hop_candidates=choices, fixed_next_hop=fixed)

    def _messages_in(self, a: int, body: ProgramBody) -> dict[str, tuple[str, ...]]:
        sets, ids = self.sets, self.sets.node_ids
        next_hops = sorted({b for c in sets.candidates.get(a, {}).values() for b in c})
        upstream = list(sets.upstream.get(a, ()))
        heard_at = [int(k) for k in np.flatnonzero(sets.reach[a]) if int(k) in self._receivers]
        near = sorted(int(b) for b in np.flatnonzero(sets.reach[a] | sets.reach[:, a]))
        priced = sorted(set(next_hops) | set(heard_at))
        powered = sorted((set(upstream) | set(near)) & sets.transmitter_set)
        senders = {"MSG.lambda": priced, "MSG.mu": priced,
                   "MSG.intf": next_hops, "MSG.intf_grad": next_hops, "MSG.power": powered,
                   "MSG.route": sorted(set(upstream).union(*(sets.upstream[k] for k in heard_at))),
                   "MSG.location": near}
        return {kw: tuple(ids[b] for b in senders.get(kw, ()) if b != a) for kw in body.messages_in}

    def _messages_out(self, a: int) -> dict[str, tuple[str, ...]]:
        """keyword -> the nodes this node sends it to (only the message types the program uses)."""
        sets, ids = self.sets, self.sets.node_ids
        upstream = set(sets.upstream.get(a, ()))
        near = {int(b) for b in np.flatnonzero(sets.reach[a] | sets.reach[:, a])}
        hears_me = {int(b) for b in np.flatnonzero(sets.reach[:, a])}  # transmitters whose signal reaches a
        next_hops = {b for c in sets.candidates.get(a, {}).values() for b in c}
        receiver = bool(upstream)
        targets = {
            "MSG.lambda": upstream | (hears_me & sets.transmitter_set) if receiver else set(),
            "MSG.mu": upstream | (hears_me & sets.transmitter_set) if receiver else set(),
            "MSG.intf": upstream, "MSG.intf_grad": upstream,
            "MSG.power": near if a in sets.transmitter_set else set(),
            "MSG.route": next_hops,
            "MSG.location": near,
        }
        used = self._body(None).messages_in
        return {kw: tuple(ids[b] for b in sorted(targets[kw] - {a})) for kw in used if targets.get(kw)}

    def instantiate(self, node_id: str) -> NodeProgram:
        """The template specialized for one node (paper Fig. 4: A drops opt_var.loc, C drops routing)."""
        role = self.role_of(node_id)
        a = role.index
        shape = self.shape_of(a)
        body = self._body(shape)
        ids, sets = self.sets.node_ids, self.sets
        header = [f"# SwarmControl node program for node {node_id} ({role.role}), instantiated from the template",
                  f"self = {node_id}"]
        sid = sets.session_ids
        by_candidates: dict[tuple[int, ...], list[str]] = {}
        for s, cands in role.next_hop_candidates.items():
            by_candidates.setdefault(cands, []).append(sid[s])
        for cands, sessions in by_candidates.items():
            header.append(f"NET.candidates = {{{', '.join(ids[b] for b in cands)}}}   # {_sessions(sessions)}")
        if shape.chooses_route:
            names = ", ".join(f"x[{node_id},{ids[b]}]" for b in sets.choice_links(a))
            header.append(f"opt_var.net.nextHop.isRouteActive ∈ {{{names}}}")
        by_hop: dict[tuple[str, int], list[str]] = {}
        for s, b in role.fixed_next_hop.items():
            kw = "NET.destination" if b == int(sets.destinations[s]) else "NET.nextHop"
            by_hop.setdefault((kw, b), []).append(sid[s])
        for (kw, b), sessions in by_hop.items():
            header.append(f"{kw} = {ids[b]}   # {_sessions(sessions)}: fixed next hop, "
                          f"NET.nextHop.isRouteActive[{ids[b]}] = 1 (routing variables removed)")
        if not shape.optimizes_location:
            pos = tuple(round(float(c), 3) for c in self.scenario.nodes[a].position_m)
            why = "hold mode" if a in sets.held else "motion not optimized"
            header.append(f"HW.location = {pos}   # {why}: opt_var.loc removed, the fixed location is used")
        if not shape.optimizes_power:
            why = "the node never transmits" if a not in sets.transmitter_set else "layer not optimized"
            header.append(f"HW.power fixed   # opt_var.phy removed ({why})")
        if role.optimizes_rate:
            header.append(f"NET.own_sessions = {{{', '.join(sets.session_ids[s] for s in role.optimizes_rate)}}}")
        inbox = self._messages_in(a, body)
        outbox = self._messages_out(a)
        receive = [f"  {kw} from {', '.join(src) or '(no neighbor)'}" for kw, src in inbox.items()]
        send = [f"  {kw} to {', '.join(dst)}" for kw, dst in outbox.items()]
        text = render(header, body, receive, send)
        return NodeProgram(node_id, role, text, shape, inbox, outbox, self)

    def instantiate_all(self) -> dict[str, NodeProgram]:
        """Every node's program (re-run after a directive change: `recompile`)."""
        return {nid: self.instantiate(nid) for nid in self.scenario.node_ids}

    def recompile(self, directive: Directive) -> ControlProgram:
        """The program of a changed directive over the same scenario and network state."""
        from decomposition.compile import compile_directive

        return compile_directive(directive, self.scenario, state=self.state)
