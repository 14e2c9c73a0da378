"""The symbolic Network Control Problem (NCP) built from a directive (paper §II-B).

One objective and a few constraint *families*, each written once over generic indices
(``g(i, k) >= 0 for (i, k) in links``), never one term per node pair. The index sets (links,
transmitters, movable nodes, ...) are named here and instantiated per scenario in
`decomposition.detection`.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from decomposition import symbols as sym
from decomposition.directive import Directive, split_objective

# index sets a family ranges over (instantiated by detection.IndexSets)
DOMAINS = {
    "links": "(i, k): k is a next-hop candidate of transmitter i for some session",
    "transmitters": "i: nodes that forward traffic (sources and relays)",
    "routers": "i: transmitters that choose among several candidates",
    "movable": "i: nodes whose location is optimized",
    "near_pairs": "(i, j): a movable node i and a node j within radio range",
    "sessions": "s: the scenario's sessions",
}


@dataclass(frozen=True)
class ConstraintFamily:
    """``expr >= 0`` (or ``== 0``) for every index tuple of ``domain``; ``coupling`` marks multi-node ones."""

    name: str
    expr: sp.Expr
    indices: tuple[sp.Idx, ...]
    domain: str
    equality: bool = False
    coupling: bool = False
    description: str = ""

    def __str__(self) -> str:
        rel = "==" if self.equality else ">="
        idx = ", ".join(str(v) for v in self.indices)
        return f"{self.name}: {self.expr} {rel} 0  for ({idx}) in {self.domain}"


@dataclass(frozen=True)
class NCP:
    """Objective (as written, with its sense) and constraint families of one directive."""

    objective: sp.Expr
    sense: str  # "minimize" | "maximize"
    constraints: tuple[ConstraintFamily, ...]
    template: str  # objective template name, or "custom"

    def family(self, name: str) -> ConstraintFamily:
        for fam in self.constraints:
            if fam.name == name:
                return fam
        raise KeyError(name)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.constraints)

    def pretty(self) -> str:
        lines = [f"{self.sense} {self.objective}", "subject to"]
        lines += [f"  {fam}" for fam in self.constraints]
        return "\n".join(lines)


def theta(tx: sp.Expr = sym.i, rx: sp.Expr = sym.k) -> sp.Expr:
    """Eq. (3): θ_ik = G(π_i, π_k) p_i − x_ik γ (N + Σ_m χ_ikm G(π_m, π_k) p_m)."""
    return sym.gain(tx, rx) * sym.p[tx] - sym.x[tx, rx] * sym.gamma * (sym.N + sym.interference(tx, rx))


def capacity(tx: sp.Expr = sym.i, rx: sp.Expr = sym.k) -> sp.Expr:
    """c_ik = W log2(1 + SINR_ik / Γ), the optimizers' smooth capacity model.

    Built unevaluated, in sympy's canonical order (the same expression as the evaluated one): nothing
    in it simplifies, and sympy's log, Pow and Mul would spend most of the NCP's construction time
    proving so through assumption queries on the interference Sum.
    """
    ratio = sym.canonical_add(sp.S.One, sym.canonical_mul(sym.sinr(tx, rx), sp.Pow(sym.Gamma, -1)))
    return sym.canonical_mul(sym.W, sp.Pow(sp.log(2), -1), sp.log(ratio, evaluate=False))


def session_load(tx: sp.Expr = sym.i, rx: sp.Expr = sym.k) -> sp.Expr:
    """Σ_s y_si x_ik r_s: the rate that node i sends over link (i, k)."""
    return sp.Sum(sym.y[sym.s, tx] * sym.x[tx, rx] * sym.r[sym.s], (sym.s, 0, sym.n_sessions - 1))


def _sum_nodes(expr: sp.Expr, idx: sp.Idx = sym.i) -> sp.Expr:
    return sp.Sum(expr, (idx, 0, sym.n_nodes - 1))


def _sum_sessions(expr: sp.Expr) -> sp.Expr:
    return sp.Sum(expr, (sym.s, 0, sym.n_sessions - 1))


def objective_of(directive: Directive) -> tuple[sp.Expr, str, str]:
    """(expression, sense, template name) of the directive's objective."""
    if directive.objective == "min_power":
        return _sum_nodes(sym.p[sym.i]), "minimize", "min_power"
    if directive.objective == "max_log_rate":
        return _sum_sessions(sp.log(sym.r[sym.s])), "maximize", "max_log_rate"
    if directive.objective == "max_sum_rate":
        return _sum_sessions(sym.r[sym.s]), "maximize", "max_sum_rate"
    sense, text = split_objective(directive.objective)
    return parse_custom(text), sense, "custom"


class _GainIndexer:
    """Lets a custom objective write G[i, k] for the gain function G(π_i, π_k)."""

    def __getitem__(self, key: tuple[sp.Expr, sp.Expr]) -> sp.Expr:
        a, b = key
        return sym.gain(a, b)


def _sum(expr: sp.Expr, *limits: sp.Basic) -> sp.Expr:
    """Sum(f, i) over a generic index's whole set (the Idx carries its range)."""
    lims = [(lim, lim.lower, lim.upper) if isinstance(lim, sp.Idx) else lim for lim in limits]
    return sp.Sum(expr, *lims)


def parse_custom(text: str) -> sp.Expr:
    """A custom objective as sympy (names checked first by `Directive.validate`)."""
    scope = {
        "p": sym.p, "x": sym.x, "r": sym.r, "pi": sym.pi, "G": _GainIndexer(), "N": sym.N, "W": sym.W,
        "gamma": sym.gamma, "Gamma": sym.Gamma, "i": sym.i, "j": sym.j, "k": sym.k, "s": sym.s,
        "Sum": _sum, "log": sp.log, "log2": lambda e: sp.log(e, 2), "exp": sp.exp, "sqrt": sp.sqrt,
        "Abs": sp.Abs, "Min": sp.Min, "Max": sp.Max,
    }
    code = compile(text, "<objective>", "eval")
    return sp.sympify(eval(code, {"__builtins__": {}}, scope))


def build_ncp(directive: Directive) -> NCP:
    """The NCP of a (validated) directive: objective template plus constraint families."""
    objective, sense, template = objective_of(directive)
    i, j, k, s = sym.i, sym.j, sym.k, sym.s
    fams: list[ConstraintFamily] = []
    phys, net = directive.optimizes("physical"), directive.optimizes("network")
    motion, transport = directive.optimizes("motion"), directive.optimizes("transport")
    min_sinr = directive.constraint("min_sinr_db")
    if template == "min_power" or min_sinr is not None:
        fams.append(ConstraintFamily(
            "sinr", theta(i, k), (i, k), "links", coupling=True,
            description="SINR_ik >= x_ik γ written as θ_ik >= 0 (eq. 3)"))
    if template in ("max_log_rate", "max_sum_rate") or (template == "custom" and directive.optimizes("transport")):
        fams.append(ConstraintFamily(
            "capacity", capacity(i, k) - session_load(i, k), (i, k), "links", coupling=True,
            description="Σ_s y_si x_ik r_s <= c_ik(p, π) = W log2(1 + SINR_ik/Γ)"))
    if phys:
        fams.append(ConstraintFamily("power_min", sym.p[i] - sym.p_min[i], (i,), "transmitters",
                                     description="p_i >= p_min"))
        fams.append(ConstraintFamily("power_max", sym.p_max[i] - sym.p[i], (i,), "transmitters",
                                     description="p_i <= p_max"))
    if net:
        fams.append(ConstraintFamily(
            "single_next_hop", _sum_nodes(sym.cand[i, k] * sym.x[i, k], k) - 1, (i,), "routers", equality=True,
            description="Σ_k a_ik x_ik = 1: one next hop among the candidates"))
    if transport or template in ("max_log_rate", "max_sum_rate"):
        fams.append(ConstraintFamily("rate_min", sym.r[s] - sym.r_min[s], (s,), "sessions",
                                     description="r_s >= r_min (QoS floor)"))
        fams.append(ConstraintFamily("rate_max", sym.r_max[s] - sym.r[s], (s,), "sessions",
                                     description="r_s <= r_max"))
    if motion:
        fams.append(ConstraintFamily(
            "speed", (sym.v_max * sym.dt) ** 2 - sym.sqnorm(sym.pi[i] - sym.pi_prev[i]), (i,), "movable",
            description="‖π_i − π_i(t−1)‖ <= v_max Δt"))
        fams.append(ConstraintFamily("geofence_min", sym.pi[i] - sym.f_min, (i,), "movable",
                                     description="π_i >= geofence lower corner (componentwise)"))
        fams.append(ConstraintFamily("geofence_max", sym.f_max - sym.pi[i], (i,), "movable",
                                     description="π_i <= geofence upper corner (componentwise)"))
        if directive.constraint("min_altitude_m") is not None or directive.constraint("max_altitude_m") is not None:
            fams.append(ConstraintFamily("altitude_min", sym.altitude(sym.pi[i]) - sym.h_min, (i,), "movable",
                                         description="altitude >= h_min"))
            fams.append(ConstraintFamily("altitude_max", sym.h_max - sym.altitude(sym.pi[i]), (i,), "movable",
                                         description="altitude <= h_max"))
        fams.append(ConstraintFamily(
            "separation", sym.sqnorm(sym.pi[i] - sym.pi[j]) - sym.d_safe ** 2, (i, j), "near_pairs", coupling=True,
            description="‖π_i − π_j‖ >= d_safe"))
    return NCP(objective, sense, tuple(fams), template)


def db_to_linear(value_db: float) -> float:
    return 10.0 ** (value_db / 10.0)


def default_gamma(directive: Directive) -> float:
    """γ (linear) of the directive, 10.7 dB (GMSK PER 10 %, MATH.md §2) when it names none."""
    value = directive.constraint("min_sinr_db")
    return db_to_linear(10.7 if value is None else float(value))
