"""The layered coupling graph (paper §II-C2, Fig. 2 right): which variables a constraint ties together.

Vertices are the scenario's variable instances, tagged (node, layer). Each constraint family is
analysed once, symbolically: its variable atoms are split into the instance's *own* atoms (indexed
by the family's indices only, e.g. p_i, x_ik, π_k in θ_ik) and *summed* atoms (indexed by a Sum's
dummy, e.g. the interferers' p_m, π_m). Instantiated over the index sets, an instance joins its own
variables pairwise and each own variable with each summed one (a star, not a clique, so a link's
interferers are not joined to each other: they are coupled only through the link's own variables,
and the graph grows with links × interferers, not with its square).

Edges are ``horizontal`` (different nodes) or ``vertical`` (same node, different layers), labelled
with every constraint instance that couples them. Couplings inside one node's layer (x_AC with x_AD
in Σ_k x_Ak = 1) need no decomposition and are counted in ``graph.graph["local_couplings"]``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import sympy as sp

from decomposition import symbols as sym
from decomposition.detection import IndexSets, Instance, instance_name
from decomposition.ncp import NCP, ConstraintFamily

LAYER_ORDER = ("motion", "physical", "network", "transport")
EDGE_STYLE = {"horizontal": ("tab:blue", "solid"), "vertical": ("tab:red", "dashed")}


@dataclass(frozen=True)
class Pattern:
    """A variable atom of a family, e.g. ``p[m]`` with m a summed dummy."""

    base: str
    indices: tuple[sp.Expr, ...]
    own: bool


def patterns(expr: sp.Expr, family_indices: tuple[sp.Idx, ...]) -> tuple[Pattern, ...]:
    """The variable atoms of an expression, own or summed (done once per family, not per instance)."""
    found: dict[tuple[str, tuple], Pattern] = {}
    for atom in expr.atoms(sp.Indexed):
        name = str(atom.base.label)
        if name not in sym.VARIABLE_BASES:
            continue
        own = all(ix in family_indices for ix in atom.indices)
        found[(name, atom.indices)] = Pattern(name, tuple(atom.indices), own)
    return tuple(sorted(found.values(), key=lambda pt: (not pt.own, pt.base, str(pt.indices))))


def _domain(family: ConstraintFamily | None, domain: str, sets: IndexSets) -> Iterator[tuple[int, ...]]:
    if domain == "links":
        yield from sets.links
    elif domain == "near_pairs":
        yield from sets.near_pairs()
    elif domain == "transmitters":
        yield from ((a,) for a in sets.transmitters)
    elif domain == "routers":
        yield from ((a,) for a in sets.routers())
    elif domain == "movable":
        yield from ((a,) for a in sets.movable)
    elif domain == "nodes":
        yield from ((a,) for a in range(sets.num_nodes))
    elif domain == "sessions":
        yield from ((s,) for s in range(len(sets.session_ids)))
    else:
        raise ValueError(f"unknown domain {domain!r}")


def _dummy_values(dummy: sp.Expr, binding: dict, sets: IndexSets) -> tuple[int, ...]:
    """The instances a Sum's dummy runs over, given the family's bound indices."""
    tx, rx = binding.get(sym.i), binding.get(sym.k)
    if dummy == sym.m:  # interferers of link (i, k)
        return sets.interferers((tx, rx))
    if dummy == sym.s:  # sessions node i carries over (i, k)
        return tuple(sess for sess, cands in sets.candidates.get(tx, {}).items() if rx is None or rx in cands)
    if dummy == sym.k:  # next-hop choices of i
        return sets.choice_links(tx)
    return ()


def _resolve(pt: Pattern, binding: dict, sets: IndexSets) -> str:
    ids = sets.session_ids if pt.base == "r" else sets.node_ids
    return instance_name(pt.base, tuple(ids[binding[ix]] for ix in pt.indices))


def _families_and_objective(ncp: NCP) -> list[tuple[str, sp.Expr, tuple[sp.Idx, ...], str]]:
    out = [(f.name, f.expr, f.indices, f.domain) for f in ncp.constraints]
    for term in sp.Add.make_args(sp.expand(ncp.objective)):
        _, rest = term.as_independent(sp.Sum)
        if isinstance(rest, sp.Sum) and len(rest.limits) == 1 and rest.limits[0][0] in (sym.i, sym.s):
            dummy = rest.limits[0][0]
            out.append(("objective", rest.function, (dummy,), "nodes" if dummy == sym.i else "sessions"))
    return out


def coupling_graph(ncp: NCP, sets: IndexSets, variables: dict[str, Instance]) -> nx.Graph:
    """The layered coupling graph of an NCP over a scenario's index sets."""
    graph = nx.Graph(local_couplings=0)
    for name, inst in variables.items():
        graph.add_node(name, node=inst.owner, layer=inst.layer, base=inst.base)
    for fam_name, expr, fam_idx, domain in _families_and_objective(ncp):
        pats = patterns(expr, fam_idx)
        own_pats = [pt for pt in pats if pt.own]
        summed = [pt for pt in pats if not pt.own]
        for values in _domain(None, domain, sets):
            binding = dict(zip(fam_idx, values, strict=True))
            label = f"{fam_name}[{','.join(_label_ids(fam_idx, values, sets))}]"
            own = [v for v in dict.fromkeys(_resolve(pt, binding, sets) for pt in own_pats) if v in variables]
            others: list[str] = []
            for pt in summed:
                for dummy in (ix for ix in pt.indices if ix not in fam_idx):
                    for val in _dummy_values(dummy, binding, sets):
                        name = _resolve(pt, {**binding, dummy: val}, sets)
                        if name in variables and name not in own:
                            others.append(name)
            others = list(dict.fromkeys(others))
            pairs = [(a, b) for n, a in enumerate(own) for b in own[n + 1:]] + [(a, b) for a in own for b in others]
            if fam_name == "single_next_hop":
                pairs += [(a, b) for n, a in enumerate(others) for b in others[n + 1:]]
            for a, b in pairs:
                _couple(graph, variables[a], variables[b], fam_name, label)
    return graph


def _label_ids(fam_idx: tuple, values: tuple, sets: IndexSets) -> list[str]:
    return [(sets.session_ids if ix in (sym.s, sym.q) else sets.node_ids)[v] for ix, v in zip(fam_idx, values,
                                                                                          strict=True)]


def _couple(graph: nx.Graph, a: Instance, b: Instance, family: str, label: str) -> None:
    if a.owner == b.owner and a.layer == b.layer:
        graph.graph["local_couplings"] += 1
        return
    kind = "horizontal" if a.owner != b.owner else "vertical"
    if graph.has_edge(a.name, b.name):
        data = graph.edges[a.name, b.name]
        data["constraints"].add(family)
        data["instances"].append(label)
    else:
        graph.add_edge(a.name, b.name, kind=kind, constraints={family}, instances=[label])


def draw_coupling_graph(graph: nx.Graph, path: str | Path, title: str = "Layered coupling graph") -> Path:
    """A PNG with one column per node and one row per layer; edge colour and dash give the kind."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    owners = sorted({str(d["node"]) for _, d in graph.nodes(data=True)})
    layers = [la for la in LAYER_ORDER if any(d["layer"] == la for _, d in graph.nodes(data=True))]
    column = {nid: c for c, nid in enumerate(owners)}
    slots: dict[tuple[str, str], int] = {}
    pos = {}
    for name, data in sorted(graph.nodes(data=True)):
        key = (str(data["node"]), data["layer"])
        slot = slots.get(key, 0)
        slots[key] = slot + 1
        row = len(layers) - 1 - layers.index(data["layer"])
        pos[name] = (column[key[0]] * 2.0 + 0.6 * slot, row * 1.5)
    width = max(7.0, 1.8 * len(owners))
    fig, ax = plt.subplots(figsize=(width, 1.6 * len(layers) + 2.5))
    for kind, (colour, style) in EDGE_STYLE.items():
        edges = [(a, b) for a, b, d in graph.edges(data=True) if d["kind"] == kind]
        # arcs, so that an edge between two vertices of one row does not run through the ones between
        nx.draw_networkx_edges(graph, pos, edgelist=edges, edge_color=colour, style=style, alpha=0.55, ax=ax,
                               arrows=True, arrowstyle="-", connectionstyle="arc3,rad=0.12", node_size=1100)
    nx.draw_networkx_nodes(graph, pos, node_color="white", edgecolors="black", node_size=1100, ax=ax)
    nx.draw_networkx_labels(graph, pos, font_size=7, ax=ax)
    ax.set_yticks([r * 1.5 for r in range(len(layers))], list(reversed(layers)))
    ax.set_xticks([c * 2.0 for c in range(len(owners))], [f"node {o}" for o in owners])
    ax.tick_params(left=True, bottom=True, labelleft=True, labelbottom=True)
    ax.margins(x=0.12, y=0.18)
    ax.set_title(title, fontsize=10)
    meaning = {"horizontal": "different nodes", "vertical": "same node, different layers"}
    handles = [Line2D([0], [0], color=c, linestyle=ls, label=f"{k} ({meaning[k]})")
               for k, (c, ls) in EDGE_STYLE.items()]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2, fontsize=8, frameon=False)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
