"""The symbol table of the Network Control Problem: indexed variables, parameters and index sets.

Everything is written once over *generic* indices (sympy `Idx` over symbolic set sizes), so the
symbolic work does not grow with the swarm: ``p[i]`` is every node's power, ``x[i, k]`` every
next-hop indicator, ``pi[i]`` every location (a 3-vector block), ``r[s]`` every session rate.
Numbers for a concrete scenario enter only at instantiation (`decomposition.detection`).

Channel gains are functions of the two locations, ``G(pi[i], pi[k])``, so the motion gradient
∇G appears in the derivatives; ``chi[i, k, m]`` is the interference weight of transmitter m on
link (i, k): ζ(channel of m, channel of i) when m transmits and m ∉ {i, k}, else 0 — it carries
the FDM plan and the "j ∈ 𝒩∖{i, k}" of eq. (1) without an expanded sum.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import sympy as sp
from sympy.core.add import _addsort
from sympy.core.mul import _mulsort

# index-set sizes: nodes and sessions
n_nodes = sp.Symbol("n", integer=True, positive=True)
n_sessions = sp.Symbol("S", integer=True, positive=True)

i, j, k, m = (sp.Idx(name, n_nodes) for name in ("i", "j", "k", "m"))
s = sp.Idx("s", n_sessions)

# optimization variables (by layer)
p = sp.IndexedBase("p", positive=True)  # physical: transmit power (W)
x = sp.IndexedBase("x")  # network: next-hop indicator of link (i, k)
pi = sp.IndexedBase("pi")  # motion: location block (3-vector, m)
r = sp.IndexedBase("r", positive=True)  # transport: session source rate (bit/s)

# parameters
G = sp.Function("G", positive=True)  # channel gain G(pi_a, pi_b), measured at the current point
chi = sp.IndexedBase("chi")  # interference weight of m on link (i, k)
y = sp.IndexedBase("y")  # y[s, i] = 1 when session s is routed through node i (current routes)
N = sp.Symbol("N", positive=True)  # noise (+ background interference) power, measured
gamma = sp.Symbol("gamma", positive=True)  # minimum SINR (linear), fixed by the directive
W = sp.Symbol("W", positive=True)  # capacity bandwidth (Hz)
Gamma = sp.Symbol("Gamma", positive=True)  # SINR gap of the capacity model (linear)
p_min = sp.IndexedBase("p_min", positive=True)
p_max = sp.IndexedBase("p_max", positive=True)
r_min = sp.IndexedBase("r_min", positive=True)
r_max = sp.IndexedBase("r_max", positive=True)
pi_prev = sp.IndexedBase("pi_prev")  # location at the previous control period
v_max = sp.Symbol("v_max", positive=True)
dt = sp.Symbol("Delta_t", positive=True)
d_safe = sp.Symbol("d_safe", positive=True)
h_min = sp.Symbol("h_min")
h_max = sp.Symbol("h_max")
f_min = sp.Symbol("f_min")  # geofence corner (3-vector)
f_max = sp.Symbol("f_max")
cand = sp.IndexedBase("a")  # a[i, k] = 1 when k is a next-hop candidate of i

# decomposition symbols
lam = sp.IndexedBase("lambda", nonnegative=True)  # prices of the relaxed coupling constraints
mu = sp.IndexedBase("mu", nonnegative=True)  # prices of the capacity constraints
tau = sp.Symbol("tau", positive=True)  # proximal weight of the DPL sub-problem
alpha = sp.Symbol("alpha", positive=True)  # dual step α(t)
t_iter = sp.Symbol("t", integer=True, positive=True)
p_t = sp.IndexedBase("p_t")  # iterate t: the linearization point (current power)
x_t = sp.IndexedBase("x_t")  # current next-hop indicators
pi_t = sp.IndexedBase("pi_t")  # current location
r_t = sp.IndexedBase("r_t")  # current session rates
own = sp.IndexedBase("o")  # o[s, i] = 1 when node i is the source of session s
q = sp.Idx("q", n_sessions)  # a second session index


class sqnorm(sp.Function):  # noqa: N801 - reads like the math
    """Squared Euclidean norm of a location block; zero for a zero displacement."""

    is_nonnegative = True

    @classmethod
    def eval(cls, arg: sp.Expr) -> sp.Expr | None:
        return sp.S.Zero if arg == 0 else None


altitude = sp.Function("altitude")  # z coordinate of a location block


class positive_part(sp.Function):  # noqa: N801 - reads like the math
    """[z]⁺ = max(0, z), kept unevaluated (a sympy Max re-simplifies on every substitution)."""

    nargs = 1

    def _sympystr(self, printer) -> str:
        return f"[{printer._print(self.args[0])}]^+"

    def _keywordstr(self, printer) -> str:
        return f"max(0, {printer._print(self.args[0])})"

    def _eval_evalf(self, prec: int) -> sp.Expr:
        return sp.Max(0, self.args[0]).evalf(prec)


def gain(a: sp.Expr, b: sp.Expr) -> sp.Expr:
    """G between the locations of nodes a and b."""
    return G(pi[a], pi[b])


def interference(link_tx: sp.Expr, link_rx: sp.Expr) -> sp.Expr:
    """Σ_m χ[i,k,m] G(π_m, π_k) p_m: the interference at the receiver of link (i, k)."""
    return sp.Sum(chi[link_tx, link_rx, m] * gain(m, link_rx) * p[m], (m, 0, n_nodes - 1))


def canonical_mul(*factors: sp.Expr) -> sp.Expr:
    """The product in sympy's canonical argument order, without evaluating it.

    For factors that do not combine (no common bases, at most one number): the result equals the
    evaluated Mul, but none of the assumption queries that sympy's Mul and Pow make to find that out
    (on a Sum of interference terms each costs milliseconds) is made.
    """
    return _canonical(sp.Mul, _mulsort, factors)


def canonical_add(*terms: sp.Expr) -> sp.Expr:
    """The sum in sympy's canonical argument order, without evaluating it (terms that do not combine)."""
    return _canonical(sp.Add, _addsort, terms)


def _canonical(op: type, sort: Callable[[list[sp.Expr]], None], items: tuple[sp.Expr, ...]) -> sp.Expr:
    """``op`` (Mul or Add) of the items' flattened arguments, sorted by ``sort`` as sympy does."""
    args = [a for item in items for a in op.make_args(item)]
    if len(args) == 1:
        return args[0]
    sort(args)
    return op._from_args(args)


def sinr(link_tx: sp.Expr, link_rx: sp.Expr) -> sp.Expr:
    """G_ik p_i / (N + Σ_m χ_ikm G_mk p_m), built without evaluation (`canonical_mul`)."""
    return canonical_mul(gain(link_tx, link_rx), p[link_tx],
                         sp.Pow(N + interference(link_tx, link_rx), -1, evaluate=False))


@dataclass(frozen=True)
class SymbolInfo:
    """What one indexed base stands for: variable (with layer) or parameter (measured / fixed)."""

    name: str
    kind: str  # "variable" | "measured" | "fixed" | "message"
    layer: str | None  # protocol layer of a variable
    keyword: str  # the template keyword it resolves to
    description: str


SYMBOLS: dict[str, SymbolInfo] = {
    info.name: info
    for info in (
        SymbolInfo("p", "variable", "physical", "opt_var.phy", "transmit power of node i (W)"),
        SymbolInfo("x", "variable", "network", "opt_var.net.nextHop.isRouteActive", "next-hop indicator x_ik"),
        SymbolInfo("pi", "variable", "motion", "opt_var.loc", "location of node i (m)"),
        SymbolInfo("r", "variable", "transport", "opt_var.rate", "source rate of session s (bit/s)"),
        SymbolInfo("G", "measured", None, "MSR.gain", "channel gain G(π_i, π_k)"),
        SymbolInfo("chi", "measured", None, "MSR.intf_weight", "interference weight of m on link (i, k)"),
        SymbolInfo("y", "measured", None, "NET.sessions", "session s routed through node i"),
        SymbolInfo("N", "measured", None, "MSR.noise", "noise + background interference power (W)"),
        SymbolInfo("gamma", "fixed", None, "HW.min_snr", "minimum SINR (linear)"),
        SymbolInfo("W", "fixed", None, "HW.bandwidth", "capacity bandwidth (Hz)"),
        SymbolInfo("Gamma", "fixed", None, "HW.snr_gap", "SINR gap of the capacity model"),
        SymbolInfo("p_min", "fixed", None, "HW.p_min", "minimum transmit power (W)"),
        SymbolInfo("p_max", "fixed", None, "HW.p_max", "maximum transmit power (W)"),
        SymbolInfo("r_min", "fixed", None, "NET.min_rate", "minimum session rate (bit/s)"),
        SymbolInfo("r_max", "fixed", None, "NET.max_rate", "maximum session rate (bit/s)"),
        SymbolInfo("pi_prev", "measured", None, "HW.location", "location at the previous period (m)"),
        SymbolInfo("v_max", "fixed", None, "HW.max_speed", "speed limit (m/s)"),
        SymbolInfo("Delta_t", "fixed", None, "HW.period", "control period (s)"),
        SymbolInfo("d_safe", "fixed", None, "HW.min_separation", "minimum separation (m)"),
        SymbolInfo("h_min", "fixed", None, "HW.min_altitude", "minimum altitude (m)"),
        SymbolInfo("h_max", "fixed", None, "HW.max_altitude", "maximum altitude (m)"),
        SymbolInfo("f_min", "fixed", None, "HW.geofence_min", "geofence lower corner (m)"),
        SymbolInfo("f_max", "fixed", None, "HW.geofence_max", "geofence upper corner (m)"),
        SymbolInfo("a", "fixed", None, "NET.candidates", "next-hop candidate mask a_ik"),
        SymbolInfo("p_t", "measured", None, "HW.power", "current transmit power (linearization point)"),
        SymbolInfo("x_t", "measured", None, "NET.nextHop", "current next-hop indicators"),
        SymbolInfo("pi_t", "measured", None, "HW.location", "current location (linearization point)"),
        SymbolInfo("r_t", "measured", None, "NET.rate", "current session rate"),
        SymbolInfo("o", "fixed", None, "NET.own_sessions", "node i is the source of session s"),
        SymbolInfo("lambda", "message", None, "MSG.lambda", "price of the SINR constraint of link (i, k)"),
        SymbolInfo("mu", "message", None, "MSG.mu", "price of the capacity constraint of link (i, k)"),
    )
}
VARIABLE_BASES = {"p": p, "x": x, "pi": pi, "r": r}
LAYER_OF = {name: SYMBOLS[name].layer for name in VARIABLE_BASES}


def base_name(expr: sp.Basic) -> str:
    """The symbol-table name of an Indexed, applied G, or plain Symbol."""
    if isinstance(expr, sp.Indexed):
        return str(expr.base.label)
    if isinstance(expr, sp.core.function.AppliedUndef):
        return str(expr.func)
    return str(expr)
