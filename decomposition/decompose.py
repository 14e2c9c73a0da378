"""Decomposition (paper §II-C2, eqs. 4–7): Taylor linearization, Lagrangian relaxation, node sub-problems.

Every coupling family g_l(v) >= 0 gets a price ν_l >= 0 (λ for SINR, μ for capacity). Around the
iterate v^t, g_l is replaced by its first-order expansion g̃_l = g_l(v^t) + Σ_i ∇_{v_i} g_l(v^t)ᵀ(v_i − v_i^t);
the gradient blocks are computed *once*, symbolically, for each role a node can play in an instance
(transmitter i, receiver k, interferer m, source of a session s). With the consistent sign,

    L(ν, v) = f(v) − Σ_l ν_l g̃_l(v) = Σ_i (f_i(v_i) − Γ_i(ν, v_i)) + const,
    Γ_i = Σ_l ν_l ∇_{v_i} g_l(v^t)ᵀ (v_i − v_i^t),

so each node solves  min_{v_i ∈ V_i}  ±f_i(v_i) − Γ_i + τ/2 ‖v_i − v_i^t‖²  (the DPL proximal term keeps
the linear sub-problem bounded), and the receivers update ν_l(t) = [ν_l(t−1) − α(t) g̃_l(t−1)]⁺ with
α(t) = α_0/√t. Because the blocks are generic in the indices, none of this grows with the swarm.

The blocks are differentiated by `index_diff`, which resolves the Kronecker deltas of indexed
derivatives while it differentiates (Σ_m f(m) δ(m, j) = f(j), known-distinct indices give 0), and the
linearized terms are assembled unevaluated (`product`, `total`, `rename`): sympy's own ``diff`` +
``simplify`` and its re-evaluation of every rebuilt Add/Pow (assumption queries on the interference
Sum) were what made a cold compile cost a quarter of a second. The gradients are the expressions
sympy's ``diff`` gives (with the deltas collapsed); the assembled sub-problem is the same up to the
order of its addends.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import sympy as sp

from decomposition import symbols as sym
from decomposition.directive import Directive
from decomposition.ncp import NCP, ConstraintFamily, build_ncp

PRICE_OF = {"sinr": sym.lam, "capacity": sym.mu}
# the node that runs a family's price update (it measures the constraint): the receiver of the link
PRICE_OWNER_ROLE = "k"
_CURRENT = {"p": sym.p_t, "x": sym.x_t, "pi": sym.pi_t, "r": sym.r_t}
_VARS = (sym.p, sym.x, sym.pi, sym.r)


def _distinct(*indices: sp.Expr) -> set[frozenset]:
    return {frozenset((a, b)) for a in indices for b in indices if a != b}


def collapse(expr: sp.Expr, distinct: set[frozenset]) -> sp.Expr:
    """Resolve the Kronecker deltas that differentiation leaves.

    δ(a, a) = 1; δ(a, b) = 0 for indices known distinct; Σ_m f(m) δ(m, q) = f(q); χ_ikm = 0 when m is an
    end of its own link (a node never interferes with its own link).
    """

    def delta(a: sp.Expr, b: sp.Expr) -> sp.Expr:
        if a == b:
            return sp.S.One
        if frozenset((a, b)) in distinct:
            return sp.S.Zero
        return sp.KroneckerDelta(a, b)

    def fold_sum(body: sp.Expr, *limits: sp.Tuple) -> sp.Expr:
        (dummy, _, _), rest = limits[0], limits[1:]
        kept, out = [], sp.S.Zero
        for term in sp.Add.make_args(sp.expand(body)):
            hits = [f for f in sp.Mul.make_args(term) if isinstance(f, sp.KroneckerDelta) and dummy in f.args]
            if hits:
                other = hits[0].args[0] if hits[0].args[1] == dummy else hits[0].args[1]
                out += collapse((term / hits[0]).subs(dummy, other), distinct)
            else:
                kept.append(term)
        if kept:
            out += sp.Sum(sp.Add(*kept), limits[0])
        return sp.Sum(out, *rest) if rest else out

    expr = expr.replace(sp.KroneckerDelta, delta)
    expr = expr.replace(lambda e: isinstance(e, sp.Sum), lambda e: fold_sum(e.function, *e.limits))
    expr = expr.replace(
        lambda e: isinstance(e, sp.Indexed) and e.base == sym.chi and e.indices[2] in e.indices[:2],
        lambda e: sp.S.Zero)
    expr = expr.replace(lambda e: isinstance(e, sp.Sum) and e.function == 0, lambda e: sp.S.Zero)
    return sp.simplify(expr) if expr.has(sp.KroneckerDelta) else expr


class _UnsupportedError(Exception):
    """An expression outside the grammar `index_diff` knows; `gradient` then falls back to sympy's diff."""


def _index_match(a: sp.Indexed, v: sp.Indexed, distinct: set[frozenset] | None, bound: frozenset) -> bool:
    """δ(a, v) over the index positions: True (the same instance) or False (different, or different at a
    position summed over, which the enclosing Sum resolves); raises when undecidable.
    ``distinct`` None: structural identity (a partial derivative w.r.t. the atom ``v`` itself)."""
    if distinct is None:
        return a == v
    if len(a.indices) != len(v.indices):
        raise _UnsupportedError(a)
    undecided = False
    for ai, vi in zip(a.indices, v.indices, strict=True):
        if ai == vi:
            continue
        if ai in bound or frozenset((ai, vi)) in distinct or (ai.is_Integer and vi.is_Integer):
            return False
        undecided = True
    if undecided:
        raise _UnsupportedError(a)
    return True


def _zero_self_interference(expr: sp.Expr) -> sp.Expr:
    """χ_ikm = 0 when m is an end of its own link."""
    if not expr.has(sym.chi):
        return expr
    ends = [a for a in expr.atoms(sp.Indexed) if a.base == sym.chi and a.indices[2] in a.indices[:2]]
    return expr.xreplace(dict.fromkeys(ends, sp.S.Zero)) if ends else expr


_ATOMS: dict[sp.Basic, frozenset] = {}  # the Indexed atoms of the Sum bodies differentiated (cleared with the caches)


def _indexed_atoms(expr: sp.Expr) -> frozenset:
    if expr not in _ATOMS:
        _ATOMS[expr] = frozenset(expr.atoms(sp.Indexed))
    return _ATOMS[expr]


def index_diff(expr: sp.Expr, v: sp.Indexed, distinct: set[frozenset] | None,
               bound: frozenset = frozenset()) -> sp.Expr:
    """∂expr/∂v for the NCP's grammar (Add, Mul, Pow with a constant exponent, log, G, Indexed, Sum).

    The Kronecker deltas are resolved while differentiating instead of afterwards: an atom with the
    same indices gives 1, one with a known-distinct index (``distinct``: pairs of indices) gives 0, and
    an atom indexed by a Sum's dummy m gives δ(m, c), which folds the sum (Σ_m f(m) δ(m, c) = f(c));
    χ_ikm with m an end of its link is 0. No sympy ``Derivative`` machinery, assumptions or simplify
    runs, which makes it ~20x faster than ``sp.diff`` + `collapse` on θ and the capacity constraint;
    anything else raises `_UnsupportedError` (then `gradient` uses sympy).
    """
    zero = sp.S.Zero
    if expr.is_Number or isinstance(expr, (sp.Symbol, sp.Idx)):
        return zero
    if isinstance(expr, sp.Indexed):
        if expr.base != v.base:
            return zero
        return sp.S.One if _index_match(expr, v, distinct, bound) else zero
    if expr.is_Add:
        return sp.Add(*(index_diff(a, v, distinct, bound) for a in expr.args))
    if expr.is_Mul:
        args = expr.args
        terms = []
        for n, factor in enumerate(args):
            d = index_diff(factor, v, distinct, bound)
            if d != 0:
                terms.append(product(*args[:n], d, *args[n + 1:]))
        return sp.Add(*terms)
    if expr.is_Pow:
        b, e = expr.args
        if not (e.is_Number or isinstance(e, sp.Symbol)):
            raise _UnsupportedError(expr)
        d = index_diff(b, v, distinct, bound)
        return zero if d == 0 else product(e, sp.Pow(b, e - 1, evaluate=False) if e != 2 else b, d)
    if isinstance(expr, sp.log) and len(expr.args) == 1:
        d = index_diff(expr.args[0], v, distinct, bound)
        return zero if d == 0 else product(d, sp.Pow(expr.args[0], -1, evaluate=False))
    if isinstance(expr, sp.core.function.AppliedUndef) and expr.func == sym.G:
        hit = False
        for arg in expr.args:
            if not isinstance(arg, sp.Indexed):
                raise _UnsupportedError(expr)
            hit |= arg.base == v.base and _index_match(arg, v, distinct, bound)
        return sp.Derivative(expr, v) if hit else zero
    if isinstance(expr, sp.Sum):
        if len(expr.limits) != 1:
            raise _UnsupportedError(expr)
        limit = expr.limits[0]
        dummy, body = limit[0], expr.function
        atoms = [a for a in _indexed_atoms(body) if a.base == v.base and dummy in a.indices]
        if distinct is None:
            if atoms:  # a summed atom may be v itself: not a structural derivative
                raise _UnsupportedError(expr)
            inner = index_diff(body, v, None, bound)
            return zero if inner == 0 else sp.Sum(inner, limit)
        inner = index_diff(body, v, distinct, bound | {dummy})
        out = [sp.Sum(inner, limit)] if inner != 0 else []
        for atom in atoms:  # Σ_m ∂f/∂a(m) δ(a(m), v): the sum folds at m = v's index
            value = None
            for ai, vi in zip(atom.indices, v.indices, strict=True):
                if ai == dummy:
                    if value is not None and value != vi:
                        raise _UnsupportedError(atom)
                    value = vi
                elif ai != vi:
                    if not (ai in bound or frozenset((ai, vi)) in distinct or (ai.is_Integer and vi.is_Integer)):
                        raise _UnsupportedError(atom)
                    value = None
                    break
            if value is None:
                continue
            part = _zero_self_interference(rename(index_diff(body, atom, None, bound), {dummy: value}))
            for der in part.atoms(sp.Derivative):  # a folded ∂G/∂π_c with c at both ends is ambiguous
                if sum(a == der.variables[0] for a in der.expr.args) > 1:
                    raise _UnsupportedError(der)
            if part != 0:
                out.append(part)
        return sp.Add(*out)
    raise _UnsupportedError(expr)


def gradient(expr: sp.Expr, wrt: sp.Indexed, distinct_indices: tuple[sp.Expr, ...]) -> sp.Expr:
    """∂expr/∂wrt with the deltas resolved, the listed indices taken pairwise distinct.

    `index_diff` does it in one pass over the generic expression; outside its grammar (a custom
    objective's functions) sympy's ``diff`` runs and `collapse` resolves the deltas it leaves.
    """
    distinct = _distinct(*distinct_indices)
    try:
        return index_diff(expr, wrt, distinct)
    except _UnsupportedError:
        return collapse(sp.diff(expr, wrt), distinct)


@lru_cache(maxsize=8)
def theta_gradient_blocks() -> dict[str, sp.Expr]:
    """MATH.md §2 P3: ∂θ_ik/∂(p_i, p_j, x_ik, π_i, π_j, π_k) with j a third node (an interferer)."""
    from decomposition.ncp import theta

    i, j, k = sym.i, sym.j, sym.k
    th = theta(i, k)
    return {
        "p_i": gradient(th, sym.p[i], (i, j, k)),
        "p_j": gradient(th, sym.p[j], (i, j, k)),
        "x_ik": gradient(th, sym.x[i, k], (i, j, k)),
        "pi_i": gradient(th, sym.pi[i], (i, j, k)),
        "pi_j": gradient(th, sym.pi[j], (i, j, k)),
        "pi_k": gradient(th, sym.pi[k], (i, j, k)),
    }


@dataclass(frozen=True)
class RoleTerm:
    """One piece of Γ_i: node i playing ``role`` in family ``family``, for its variable ``base``.

    ``gradient`` is generic (in the variables); ``term`` is ν·∇_{v_i} g(v^t)·(v_i − v_i^t) with i as the
    node, summed over the other indices (a product with a π block is the inner product).
    """

    family: str
    role: str  # "transmitter" | "receiver" | "interferer" | "source"
    base: str
    gradient: sp.Expr  # ∇ of g w.r.t. the node's variable, generic in i
    term: sp.Expr


def _delta(base: sp.IndexedBase, *idx: sp.Expr) -> sp.Expr:
    name = str(base.label)
    return base[idx] - _CURRENT[name][idx]


@lru_cache(maxsize=32)
def role_terms(family: ConstraintFamily) -> tuple[RoleTerm, ...]:
    """Γ_i's pieces for a link family over (i, k): node i as transmitter, receiver and interferer."""
    if family.indices != (sym.i, sym.k):
        raise ValueError(f"role_terms expects a link family over (i, k), got {family.name}")
    price = PRICE_OF[family.name]
    i, j, k, q = sym.i, sym.j, sym.k, sym.q
    g = family.expr
    out: list[RoleTerm] = []
    nodes = (0, sym.n_nodes - 1)
    memo: dict[sp.Basic, sp.Basic] = {}  # at_iterate of the blocks' common subexpressions, once

    def add(role: str, base: sp.IndexedBase, grad: sp.Expr, dv: sp.Expr, price_idx: tuple, sums: tuple) -> None:
        if grad == 0:
            return
        term = new_sum(product(price[price_idx], at_iterate(grad, memo), dv), *sums)
        out.append(RoleTerm(family.name, role, str(base.label), grad, term))

    # node i transmits on (i, k): blocks w.r.t. its own p_i, x_ik, π_i, summed over receivers k
    for base, idx in ((sym.p, (i,)), (sym.x, (i, k)), (sym.pi, (i,))):
        grad = gradient(g, base[idx], (i, j, k))
        add("transmitter", base, grad, _delta(base, *idx), (i, k), ((k, *nodes),))
    # node i receives on (j, i): the π_k block with (i, k) -> (j, i)
    grad = rename(gradient(g, sym.pi[k], (i, j, k)), {i: j, k: i})  # simultaneous
    add("receiver", sym.pi, grad, _delta(sym.pi, i), (j, i), ((j, *nodes),))
    # node i interferes with (j, k): the p_m, π_m blocks with (i, k, m) -> (j, k, i)
    for base in (sym.p, sym.pi):
        grad = rename(gradient(g, base[j], (i, j, k)), {i: j, j: i})  # simultaneous swap
        add("interferer", base, grad, _delta(base, i), (j, k), ((j, *nodes), (k, *nodes)))
    # node i is the source of session q carried on (i', k): the r_q block
    if g.has(sym.r):
        grad = collapse(gradient(g, sym.r[q], (i, j, k)).xreplace({i: j}), _distinct(i, j, k))
        add("source", sym.r, sym.own[q, i] * grad, _delta(sym.r, q), (j, k),
            ((j, *nodes), (k, *nodes), (q, 0, sym.n_sessions - 1)))
    return tuple(out)


def own_objective(ncp: NCP) -> tuple[sp.Expr, tuple[str, ...]]:
    """f_i: node i's share of the objective (separable Sum terms; sessions through o[s, i]).

    Returns the expression in minimize form and the names of any objective terms that are not
    separable, which are then linearized like the coupling constraints.
    """
    sign = -1 if ncp.sense == "maximize" else 1
    own_part = sp.S.Zero
    coupled: list[str] = []
    for term in sp.Add.make_args(sp.expand(ncp.objective)):
        coeff, rest = term.as_independent(sp.Sum)
        if isinstance(rest, sp.Sum) and len(rest.limits) == 1:
            dummy = rest.limits[0][0]
            body = rest.function
            if dummy == sym.i:
                own_part += coeff * body
                continue
            if dummy == sym.s:
                own_part += coeff * sp.Sum(sym.own[sym.s, sym.i] * body, (sym.s, 0, sym.n_sessions - 1))
                continue
        if term.free_symbols & {sym.p.label, sym.x.label, sym.pi.label, sym.r.label}:
            coupled.append(str(term))
    return sign * own_part, tuple(coupled)


@dataclass(frozen=True)
class Decomposition:
    """The decomposed NCP: node-generic sub-problem, Γ_i pieces, price updates, messages."""

    ncp: NCP
    own_objective: sp.Expr  # f_i in minimize form, generic node i
    role_terms: tuple[RoleTerm, ...]
    Gamma_i: sp.Expr  # Γ_i(ν, v_i), generic node i
    subproblem: sp.Expr  # f_i − Γ_i + τ/2 ‖v_i − v_i^t‖², minimized over V_i
    price_updates: dict[str, sp.Expr]  # family -> ν_ik(t) = [ν_ik(t−1) − α(t) g̃_ik]⁺
    at_iterate: dict[str, sp.Expr]  # family -> g̃_ik at v^t (= g_ik(v^t)), the dual update's input
    local_constraints: tuple[str, ...]  # families each node keeps in V_i
    coupled_objective_terms: tuple[str, ...]


@lru_cache(maxsize=8)
def _proximal_part(base: str) -> sp.Expr:
    i, k = sym.i, sym.k
    # squares built as is: (v − v^t)² cannot simplify, and sympy's Pow would query assumptions to prove it
    if base == "p":
        return sp.Pow(_delta(sym.p, i), 2, evaluate=False)
    if base == "x":
        return new_sum(sp.Pow(_delta(sym.x, i, k), 2, evaluate=False), (k, 0, sym.n_nodes - 1))
    if base == "pi":
        return sym.sqnorm(_delta(sym.pi, i))
    return new_sum(product(sym.own[sym.q, i], sp.Pow(_delta(sym.r, sym.q), 2, evaluate=False)),
                   (sym.q, 0, sym.n_sessions - 1))


@lru_cache(maxsize=32)
def proximal(bases: tuple[str, ...]) -> sp.Expr:
    """τ/2 ‖v_i − v_i^t‖² over the node's variable blocks."""
    return sym.canonical_mul(sp.S.Half, sym.tau, sym.canonical_add(*(_proximal_part(b) for b in bases)))


def _new_sum(function: sp.Expr, limits: tuple[sp.Tuple, ...]) -> sp.Sum:
    """A Sum over already-processed limits, without re-processing them (sympy's constructor
    re-folds Piecewise over the whole body on every call)."""
    obj = sp.Expr.__new__(sp.Sum)
    obj._args = (function, *limits)
    obj.is_commutative = function.is_commutative
    return obj


def new_sum(function: sp.Expr, *limits: tuple) -> sp.Expr:
    """Σ over ``(dummy, lo, hi)`` limits, one Sum for all of them (as sympy denests), body as built."""
    if function == 0:
        return sp.S.Zero
    return _new_sum(function, tuple(sp.Tuple(*lim) for lim in limits))


def product(*factors: sp.Expr) -> sp.Expr:
    """The product unevaluated (`symbols.canonical_mul`), numeric coefficients multiplied out.

    The factors of the derivatives and linearized terms are large and already canonical; sympy's
    Mul would flatten them again and rebuild every power, each with fresh assumption queries.
    Powers of a common base are not combined (the chain rule here never makes any).
    """
    coeff, rest = sp.S.One, []
    for f in factors:
        for a in sp.Mul.make_args(f):
            if a.is_Number:
                coeff *= a
            else:
                rest.append(a)
    if coeff == 0:
        return sp.S.Zero
    if not rest:
        return coeff
    return sym.canonical_mul(*rest) if coeff == 1 else sym.canonical_mul(coeff, *rest)


def total(*terms: sp.Expr) -> sp.Expr:
    """The sum as is (unevaluated), zeros dropped: like `product`, for the large linearized terms."""
    args = tuple(t for t in terms if t != 0)
    if not args:
        return sp.S.Zero
    return args[0] if len(args) == 1 else sp.Add._from_args(args)


def rename(expr: sp.Expr, mapping: dict[sp.Basic, sp.Basic],
           memo: dict[sp.Basic, sp.Basic] | None = None) -> sp.Expr:
    """``expr.xreplace(mapping)`` for a *renaming* (an IndexedBase for another, an index for another).

    A renaming keeps the tree's structure, so the tree is rebuilt as is (``evaluate=False``): no
    canonicalization and no assumption queries, which ``xreplace`` repeats on every Add, Pow and log
    it rebuilds. The result is equal to the xreplace one up to the order of Add/Mul arguments.
    """
    memo = {} if memo is None else memo  # shared by calls with the same mapping

    def walk(e: sp.Basic) -> sp.Basic:
        if e in mapping:
            return mapping[e]
        if not e.args:
            return e
        if e in memo:
            return memo[e]
        args = tuple(walk(a) for a in e.args)
        if all(a is b for a, b in zip(args, e.args, strict=True)):
            out = e
        elif e.is_Add or e.is_Mul:
            out = e.func._from_args(args, e.is_commutative)
        elif e.is_Pow:
            out = sp.Pow(*args, evaluate=False)
        elif isinstance(e, sp.Indexed):
            out = sp.Indexed(*args)
        elif isinstance(e, sp.Sum):
            out = _new_sum(args[0], args[1:])
        elif isinstance(e, sp.Derivative):
            out = sp.Derivative(*args, evaluate=False)
        elif isinstance(e, sp.Function):
            out = e.func(*args, evaluate=False)
        else:
            out = e.func(*args)
        memo[e] = out
        return out

    return walk(expr)


_ITERATE = {sym.p: sym.p_t, sym.x: sym.x_t, sym.pi: sym.pi_t, sym.r: sym.r_t}


def at_iterate(expr: sp.Expr, memo: dict[sp.Basic, sp.Basic] | None = None) -> sp.Expr:
    """expr evaluated at the iterate v^t (every variable replaced by its current value)."""
    return rename(expr, _ITERATE, memo)


@lru_cache(maxsize=32)
def _at_iterate(family: ConstraintFamily) -> sp.Expr:
    """g̃_ik at its own linearization point v^t, which is g_ik(v^t): what the receiver measures."""
    return at_iterate(family.expr)


def subproblem_pieces(f_i: sp.Expr, terms: tuple[RoleTerm, ...] | list[RoleTerm],
                      bases: tuple[str, ...]) -> tuple[sp.Expr, ...]:
    """The addends of f_i − Γ_i + τ/2 ‖v_i − v_i^t‖² over the blocks ``bases`` (the template's
    printer and the role specialization work addend by addend)."""
    return (f_i, *(product(sp.S.NegativeOne, t.term) for t in terms if t.base in bases),
            proximal(bases) if bases else sp.S.Zero)


def decompose_ncp(ncp: NCP, optimized_bases: tuple[str, ...]) -> Decomposition:
    """Relax the link families with prices, linearize, and split into the node-generic sub-problem."""
    coupled = [f for f in ncp.constraints if f.name in PRICE_OF]
    terms: list[RoleTerm] = []
    for fam in coupled:
        terms.extend(t for t in role_terms(fam) if t.base in optimized_bases)
    Gamma_i = total(*(t.term for t in terms))
    f_i, coupled_obj = own_objective(ncp)
    sub = total(*subproblem_pieces(f_i, terms, optimized_bases))
    step = sym.alpha / sp.sqrt(sym.t_iter)
    updates = {f.name: sym.positive_part(total(PRICE_OF[f.name][sym.i, sym.k],
                                               product(sp.S.NegativeOne, step, _at_iterate(f))))
               for f in coupled}
    local = tuple(f.name for f in ncp.constraints if f.name not in PRICE_OF)
    return Decomposition(ncp, f_i, tuple(terms), Gamma_i, sub, updates,
                         {f.name: _at_iterate(f) for f in coupled}, local, coupled_obj)


@lru_cache(maxsize=64)
def _cached(signature: tuple, bases: tuple[str, ...]) -> Decomposition:
    objective, layers, min_sinr, altitude = signature
    constraints = {"min_sinr_db": 0.0} if min_sinr else {}
    if altitude:
        constraints["min_altitude_m"] = 0.0
    return decompose_ncp(build_ncp(Directive(objective, layers, constraints=constraints)), bases)


def symbolic_signature(directive: Directive) -> tuple:
    """What the symbolic NCP depends on: objective, layers, and which optional families exist.

    Numbers, holds and fixed next hops enter only at instantiation, so changing them reuses the
    cached decomposition.
    """
    altitude = any(directive.constraint(n) is not None for n in ("min_altitude_m", "max_altitude_m"))
    return (directive.objective, tuple(sorted(directive.layers)), directive.constraint("min_sinr_db") is not None,
            altitude)


def decompose(directive: Directive) -> Decomposition:
    """The decomposition of a directive (cached by `symbolic_signature`)."""
    layer_base = {"physical": "p", "network": "x", "motion": "pi", "transport": "r"}
    bases = tuple(layer_base[la] for la in ("physical", "network", "motion", "transport") if directive.optimizes(la))
    return _cached(symbolic_signature(directive), bases)
