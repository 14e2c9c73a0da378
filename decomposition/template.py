"""Template program generation (paper §II-C3, Fig. 4): the decomposed sub-problem as keyword text.

`KeywordPrinter` writes the node-generic sympy sub-problem with the keyword library's names: the
node's own index prints as ``self``, its variables as ``opt_var.*``, its registers as ``HW.*`` /
``MSR.*`` / ``NET.*`` and its neighbors' values as ``MSG.*``. The interference sums become the
measured ``MSR.intf`` (at the node's own receiver) or the received ``MSG.intf`` (a neighbor's).

`specialize_expr` applies a node's role symbolically (hold mode: π_i ↦ π_i^t, i.e. HW.location; fixed
next hop: x_ik ↦ x_ik^t; no power/rate: likewise); the result depends only on the role's *shape*,
so it is cached and shared by every node with that shape. `program_body` specializes and prints the
sub-problem addend by addend (a linearized term of a frozen block is zero), each addend printed
once for all shapes (the caches are emptied by `clear_caches`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import sympy as sp
from sympy.printing.str import StrPrinter

from decomposition import symbols as sym
from decomposition.decompose import Decomposition, rename, subproblem_pieces
from decomposition.ncp import ConstraintFamily

_INDEX_NAMES = {sym.i: "self"}
_SUM_RANGES = {sym.k: "NET.neighbors", sym.j: "NET.neighbors", sym.m: "NET.neighbors",
               sym.s: "NET.sessions", sym.q: "NET.own_sessions"}
_PLAIN = {
    "N": "MSR.noise", "gamma": "HW.min_snr", "W": "HW.bandwidth", "Gamma": "HW.snr_gap", "tau": "HW.prox",
    "alpha": "HW.step", "t": "HW.iteration", "v_max": "HW.max_speed", "Delta_t": "HW.period",
    "d_safe": "HW.min_separation", "h_min": "HW.min_altitude", "h_max": "HW.max_altitude",
    "f_min": "HW.geofence_min", "f_max": "HW.geofence_max",
}
_VARIABLE_KW = {"p": "opt_var.phy", "x": "opt_var.net.nextHop.isRouteActive", "pi": "opt_var.loc",
                "r": "opt_var.rate"}
_OWN_REGISTER = {"p_t": "HW.power", "x_t": "NET.nextHop.isRouteActive", "pi_t": "HW.location",
                 "p_min": "HW.p_min", "p_max": "HW.p_max", "pi_prev": "HW.location", "a": "NET.candidates"}
_OTHER_MESSAGE = {"p_t": "MSG.power", "x_t": "MSG.route", "pi_t": "MSG.location"}
_INDEXED_KW = {"lambda": "MSG.lambda", "mu": "MSG.mu", "chi": "MSR.intf_weight", "y": "NET.sessions",
               "r_t": "NET.rate", "r_min": "NET.min_rate", "r_max": "NET.max_rate"}


class KeywordPrinter(StrPrinter):
    """sympy -> template text with keywords (node index ``i`` printed as ``self``)."""

    printmethod = "_keywordstr"  # not Indexed._sympystr, which would bypass the keyword names

    def _idx(self, ix: sp.Expr) -> str:
        if ix in _INDEX_NAMES:
            return _INDEX_NAMES[ix]
        return ix.name if isinstance(ix, sp.Idx) else str(ix)

    def _print_Idx(self, expr: sp.Idx) -> str:  # noqa: N802 - sympy's printer protocol
        return self._idx(expr)

    def _print_Symbol(self, expr: sp.Symbol) -> str:  # noqa: N802 - sympy's printer protocol
        return _PLAIN.get(expr.name, expr.name)

    def _print_Indexed(self, expr: sp.Indexed) -> str:  # noqa: N802 - sympy's printer protocol
        base, idx = str(expr.base.label), expr.indices
        own = idx[0] == sym.i
        args = ",".join(self._idx(ix) for ix in idx)
        if base in _VARIABLE_KW:
            if base == "x":
                return f"{_VARIABLE_KW[base]}[{self._idx(idx[1])}]" if own else f"MSG.route[{args}]"
            if base == "r":
                return f"opt_var.rate[{args}]"
            return _VARIABLE_KW[base] if own else f"{_OTHER_MESSAGE[base + '_t']}[{args}]"
        if base == "a":
            return f"NET.candidates[{self._idx(idx[1])}]"
        if base == "o":
            return f"NET.own_sessions[{self._idx(idx[0])}]"
        if base in _OWN_REGISTER and own and base != "x_t":
            return _OWN_REGISTER[base]
        if base == "x_t" and own:
            return f"NET.nextHop.isRouteActive[{self._idx(idx[1])}]"
        if base in _OTHER_MESSAGE and not own:
            return f"{_OTHER_MESSAGE[base]}[{args}]"
        return f"{_INDEXED_KW.get(base, base)}[{args}]"

    def _print_Function(self, expr: sp.Function) -> str:  # noqa: N802 - sympy's printer protocol
        if expr.func == sym.G:
            return f"MSR.gain[{','.join(self._idx(a.indices[0]) for a in expr.args)}]"
        return super()._print_Function(expr)

    def _print_Derivative(self, expr: sp.Derivative) -> str:  # noqa: N802 - sympy's printer protocol
        inner = expr.expr
        if inner.func == sym.G:
            ends = [self._idx(a.indices[0]) for a in inner.args]
            wrt = self._idx(expr.variables[0].indices[0])
            return f"MSR.gain_grad[{','.join(ends)};d{wrt}]"
        return super()._print_Derivative(expr)

    def _print_Sum(self, expr: sp.Sum) -> str:  # noqa: N802 - sympy's printer protocol
        (dummy, _, _), *rest = expr.limits
        body = expr.function
        if dummy == sym.m and body.has(sym.chi):
            chi_atom = next(a for a in body.atoms(sp.Indexed) if a.base == sym.chi)
            tx, rx = chi_atom.indices[0], chi_atom.indices[1]
            where = "MSR" if rx == sym.i else "MSG"
            name = "intf_grad" if body.has(sp.Derivative) else "intf"
            inner = f"{where}.{name}[{self._idx(tx)},{self._idx(rx)}]"
        elif dummy == sym.j and rest and rest[0][0] == sym.k and body.has(sym.y):
            # Σ_{(j,k)} μ_jk x_jk y_qj: the links that carry session q, i.e. its path price
            inner = f"sum({self._print(body)} for (j,k) in NET.path_links[q])"
            rest = rest[1:]
        else:
            inner = f"sum({self._print(body)} for {self._idx(dummy)} in {_SUM_RANGES.get(dummy, dummy)})"
        for lim in rest:
            inner = f"sum({inner} for {self._idx(lim[0])} in {_SUM_RANGES.get(lim[0], lim[0])})"
        return inner


def to_text(expr: sp.Expr) -> str:
    return KeywordPrinter({"order": "none"}).doprint(expr)  # args order: canonical, no costly sorting


# what the printer and the specializer derived, by expression: shared by all shapes and directives
# until `clear_caches` (which `decomposition.compile.clear_symbolic_caches` calls)
_TEXTS: dict[sp.Basic, str] = {}
_FROZEN: dict[tuple[sp.Basic, frozenset[str]], sp.Expr] = {}
_OWN_BASES: dict[sp.Basic, frozenset[str]] = {}
_HAS_OWN: dict[sp.Basic, bool] = {}


def clear_caches() -> None:
    for cache in (_TEXTS, _FROZEN, _OWN_BASES, _HAS_OWN):
        cache.clear()


def _text(expr: sp.Expr) -> str:
    if expr not in _TEXTS:
        _TEXTS[expr] = to_text(expr)
    return _TEXTS[expr]


def _sum_text(terms: tuple[sp.Expr, ...]) -> str:
    """The printed sum of ``terms``, written term by term (each printed once, then cached)."""
    out = ""
    for term in terms:
        if term == 0:
            continue
        t = _text(term)
        out = t if not out else (f"{out} - {t[1:]}" if t.startswith("-") else f"{out} + {t}")
    return out or "0"


@dataclass(frozen=True)
class RoleShape:
    """The parts of a role that change the program text (cache key of `specialize`)."""

    optimizes_power: bool
    optimizes_location: bool
    chooses_route: bool
    optimizes_rate: bool
    receives_links: bool = True  # runs the price update of the links it receives


def _drop_zero_sums(expr: sp.Expr) -> sp.Expr:
    return expr.replace(lambda e: isinstance(e, sp.Sum) and e.function == 0, lambda e: sp.S.Zero)


# a node's own blocks as they appear in the generic expressions, and their values at the iterate
_OWN_ATOMS = {"pi": (sym.pi[sym.i], sym.pi_t[sym.i]), "p": (sym.p[sym.i], sym.p_t[sym.i]),
              "x": (sym.x[sym.i, sym.k], sym.x_t[sym.i, sym.k]), "r": (sym.r[sym.q], sym.r_t[sym.q])}


def frozen_bases(shape: RoleShape) -> frozenset[str]:
    """The blocks a role does not optimize."""
    return frozenset(b for b, on in (("pi", shape.optimizes_location), ("p", shape.optimizes_power),
                                     ("x", shape.chooses_route), ("r", shape.optimizes_rate)) if not on)


def _freeze(expr: sp.Expr, frozen: frozenset[str]) -> sp.Expr:
    reps = {_OWN_ATOMS[b][0]: _OWN_ATOMS[b][1] for b in frozen}
    return _drop_zero_sums(expr.xreplace(reps)) if reps else expr


def specialize_expr(expr: sp.Expr, shape: RoleShape) -> sp.Expr:
    """Freeze the blocks a role does not optimize at their current values (the paper's Fig. 4)."""
    return _freeze(expr, frozen_bases(shape))


def _specialized(expr: sp.Expr, shape: RoleShape) -> sp.Expr:
    """`specialize_expr`, computed once per expression and set of frozen blocks it contains."""
    if expr not in _OWN_BASES:
        atoms = expr.atoms(sp.Indexed)
        _OWN_BASES[expr] = frozenset(b for b, (atom, _) in _OWN_ATOMS.items() if atom in atoms)
    key = (expr, frozen_bases(shape) & _OWN_BASES[expr])
    if key not in _FROZEN:
        _FROZEN[key] = _freeze(expr, key[1])
    return _FROZEN[key]


def _has_own_variable(expr: sp.Expr) -> bool:
    if expr not in _HAS_OWN:
        _HAS_OWN[expr] = any(str(a.base.label) in sym.VARIABLE_BASES and (a.indices[0] == sym.i or str(
            a.base.label) == "r") for a in expr.atoms(sp.Indexed))
    return _HAS_OWN[expr]


def _update_line(name: str, expr: sp.Expr) -> str:
    """The receiver's price update ν_ji := [...]⁺, written from node i's side (link (j, self))."""
    if expr not in _TEXTS:
        _TEXTS[expr] = to_text(rename(expr, {sym.i: sym.j, sym.k: sym.i}))
    return f"  {'MSG.lambda' if name == 'sinr' else 'MSG.mu'}[j,self] := {_TEXTS[expr]}"


def _constraint_line(fam: ConstraintFamily, expr: sp.Expr) -> str:
    rel = "==" if fam.equality else ">="
    return f"  {fam.name}: {_text(expr)} {rel} 0"


@dataclass(frozen=True)
class ProgramBody:
    """The printed parts of a (template or specialized) program."""

    variables: tuple[str, ...]
    objective: str
    constraints: tuple[str, ...]
    price_updates: tuple[str, ...]
    messages_in: tuple[str, ...]


_VAR_LINES = {
    "p": "  opt_var.phy                                   # physical: transmit power p_i",
    "x": "  opt_var.net.nextHop.isRouteActive[k], k in NET.candidates   # network: next hop x_ik",
    "pi": "  opt_var.loc                                   # motion: next location π_i",
    "r": "  opt_var.rate[q], q in NET.own_sessions        # transport: source rates r_q",
}


def program_body(dec: Decomposition, shape: RoleShape | None, bases: tuple[str, ...]) -> ProgramBody:
    """Template (shape None) or role-specialized body, printed with keywords.

    The sub-problem is specialized addend by addend: a linearized term ν ∇g(v^t)ᵀ(v_i − v_i^t) of a
    block the role does not optimize is zero (v_i = v_i^t), the own objective f_i has that block
    frozen, and the proximal term keeps the optimized blocks only — the same expression as
    `specialize_expr` of the whole sub-problem, each addend printed once for all roles.
    """
    keep = bases if shape is None else tuple(
        b for b, on in (("p", shape.optimizes_power), ("x", shape.chooses_route), ("pi", shape.optimizes_location),
                        ("r", shape.optimizes_rate)) if on and b in bases)
    f_i = dec.own_objective if shape is None else _specialized(dec.own_objective, shape)
    pieces = subproblem_pieces(f_i, dec.role_terms, keep)
    lines = []
    for fam in dec.ncp.constraints:
        if fam.name in dec.price_updates:
            continue
        expr = fam.expr if shape is None else _specialized(fam.expr, shape)
        if _has_own_variable(expr) or (fam.name == "rate_min" and "r" in keep) or (
                fam.name == "rate_max" and "r" in keep):
            if fam.indices == (sym.s,):
                expr = rename(expr, {sym.s: sym.q})
            lines.append(_constraint_line(fam, expr))
    updates = tuple(_update_line(name, expr) for name, expr in dec.price_updates.items()
                    if shape is None or shape.receives_links)
    objective = _sum_text(pieces)
    text = " ".join((objective, *updates, *lines))
    used = {tok.split("[")[0] for tok in re.split(r"[\s()*+/-]+", text) if tok.startswith("MSG.")}
    if "MSR.gain_grad" in text or "MSR.intf_grad" in text:
        used.add("MSG.location")  # the gain gradient needs the other end's location
    used = sorted(used)
    objective = objective if keep else "(nothing: the node optimizes no variable)"
    return ProgramBody(tuple(_VAR_LINES[b] for b in keep), objective, tuple(lines), updates, tuple(used))


def render(header: list[str], body: ProgramBody, receive: list[str] | None = None,
           send: list[str] | None = None) -> str:
    """The program text: header, variables, objective, constraints, price updates, messages."""
    no_vars = ("  (none: the node only updates the prices of the links it receives)",)
    out = [*header, "variables:", *(body.variables or no_vars),
           "minimize:", f"  {body.objective}", "subject to:", *(body.constraints or ("  (none)",))]
    if body.price_updates:
        out += ["price update (for every link (j, self) this node receives, α(t) = HW.step/sqrt(HW.iteration)):",
                *body.price_updates]
    out += ["receive:", *(receive if receive is not None else [f"  {m}" for m in body.messages_in])]
    if send is not None:
        out += ["send:", *(send or ["  (nothing)"])]
    return "\n".join(out) + "\n"
