"""The symbolic NCP: indexed templates (size-independent), other objectives, custom expressions, scaling."""

from __future__ import annotations

import pytest
import sympy as sp

from decomposition import symbols as sym
from decomposition.compile import compile_directive
from decomposition.decompose import decompose
from decomposition.directive import Directive, DirectiveError
from decomposition.ncp import build_ncp
from swarm_env import scenarios


def test_min_power_ncp_is_indexed_not_expanded():
    ncp = build_ncp(Directive("min_power", ["motion", "physical", "network"], constraints={"min_sinr_db": 5}))
    assert ncp.sense == "minimize"
    assert ncp.objective == sp.Sum(sym.p[sym.i], (sym.i, 0, sym.n_nodes - 1))
    sinr = ncp.family("sinr")
    assert sinr.indices == (sym.i, sym.k) and sinr.domain == "links" and sinr.coupling
    # θ_ik = G_ik p_i − x_ik γ (N + Σ_m χ_ikm G_mk p_m): one Sum, no per-pair terms
    assert len(sinr.expr.atoms(sp.Sum)) == 1
    assert sinr.expr.atoms(sp.Indexed) >= {sym.p[sym.i], sym.x[sym.i, sym.k], sym.p[sym.m]}
    assert set(ncp.names) >= {"power_min", "power_max", "single_next_hop", "speed", "geofence_min", "separation"}
    assert ncp.family("single_next_hop").equality


def test_max_log_rate_ncp_has_capacity_with_gap():
    ncp = build_ncp(Directive("max_log_rate", ["physical", "transport"]))
    assert ncp.sense == "maximize"
    assert ncp.objective == sp.Sum(sp.log(sym.r[sym.s]), (sym.s, 0, sym.n_sessions - 1))
    cap = ncp.family("capacity").expr
    assert cap.has(sym.W) and cap.has(sym.Gamma) and cap.has(sym.r[sym.s])
    assert "single_next_hop" not in ncp.names and "speed" not in ncp.names  # layers not optimized


def test_symbolic_work_does_not_depend_on_swarm_size():
    d = Directive("min_power", ["physical", "network"], constraints={"min_sinr_db": 10.0})
    small = compile_directive(d, scenarios.swarm(16))
    large = compile_directive(d, scenarios.swarm(64))
    assert small.decomposition is large.decomposition  # the same cached symbolic object
    assert small.template == large.template


def test_max_log_rate_program_on_s1():
    prog = compile_directive(Directive("max_log_rate", ["physical", "transport"]), "s1")
    assert {v.owner for v in prog.variables.values() if v.base == "r"} == {"S1", "S2"}
    assert all(v.layer == "transport" for v in prog.variables.values() if v.base == "r")
    assert "MSG.mu" in {m.keyword for m in prog.messages}
    s1 = prog.instantiate("S1")
    assert s1.role.optimizes_rate == (0,)
    assert "opt_var.rate" in s1.text and "NET.own_sessions = {session1}" in s1.text
    r1 = prog.instantiate("R1")
    assert r1.role.optimizes_rate == () and "opt_var.rate" not in r1.text.split("variables:", 1)[1].split(
        "minimize:", 1)[0]
    # routes are parameters when the network layer is not optimized
    assert all(p.kind in ("excluded_layer", "fixed_route") for p in prog.parameters.values() if p.base == "x")
    assert not r1.role.next_hop_candidates


def test_source_rate_gradient_is_the_path_price():
    dec = decompose(Directive("max_log_rate", ["physical", "transport"]))
    (src,) = [t for t in dec.role_terms if t.role == "source"]
    assert src.gradient == -sym.own[sym.q, sym.i] * sym.x[sym.j, sym.k] * sym.y[sym.q, sym.j]


def test_custom_objective_compiles_and_couples_layers():
    d = Directive("minimize: Sum(p[i] + 0.1*p[i]*G[i, i], i)", ["physical"])
    prog = compile_directive(d, "toy")
    assert prog.ncp.template == "custom" and prog.ncp.sense == "minimize"
    assert prog.ncp.objective.has(sym.G(sym.pi[sym.i], sym.pi[sym.i]))
    custom = compile_directive(Directive("maximize: Sum(log(r[s]), s)", ["transport", "physical"]), "toy")
    assert custom.ncp.sense == "maximize" and "capacity" in custom.ncp.names


def test_custom_objective_unknown_symbol_fails_compile():
    with pytest.raises(DirectiveError, match="unknown symbol 'q'"):
        compile_directive(Directive("minimize: Sum(q[i], i)", ["physical"]), "toy")


def test_fixed_next_hop_from_the_directive():
    d = Directive("min_power", ["physical", "network"], constraints={"min_sinr_db": 10.0}, fixed_next_hop={"A": "D"})
    prog = compile_directive(d, "toy")
    assert prog.parameters["x[A,D]"].kind == "fixed_route"
    assert "x[A,C]" not in prog.variables and "x[B,C]" in prog.variables
    a = prog.instantiate("A")
    assert a.role.fixed_next_hop == {0: 3} and "opt_var.net" not in a.text


def test_compile_and_instantiate_scale():
    d = Directive("min_power", ["motion", "physical", "network"], constraints={"min_sinr_db": 10.0})
    scenario = scenarios.swarm(200)
    programs = compile_directive(d, scenario).instantiate_all()
    assert len(programs) == 200  # its speed is measured by `python -m decomposition.bench_compile`


def test_next_hop_candidates_carry_the_session_and_get_closer():
    prog = compile_directive(Directive("max_log_rate", ["physical", "transport", "network"]), "s1")
    sets = prog.sets
    for a, per in sets.candidates.items():
        for s, cands in per.items():
            for b in cands:
                assert sets.reach[a, b]
                assert sets.hops[s, b] == sets.hops[s, a] - 1
                assert b != sets.sources[s]
                assert sets.roles[b] == "relay" or b == sets.destinations[s]
    # a relay's routing variables exist only where it has a choice
    for name, inst in prog.variables.items():
        if inst.base == "x":
            a = sets.index[inst.index[0]]
            assert sets.index[inst.index[1]] in sets.choice_links(a), name


@pytest.mark.parametrize("objective", ["min_power", "max_log_rate"])
def test_index_diff_equals_sympy_diff_on_the_coupling_families(objective):
    """The one-pass differentiator gives sympy's diff with the Kronecker deltas collapsed, block by block."""
    from decomposition.decompose import PRICE_OF, _distinct, collapse, index_diff

    i, j, k, q = sym.i, sym.j, sym.k, sym.q
    ncp = build_ncp(Directive(objective, ["physical", "transport"], constraints={"min_sinr_db": 5.0}))
    families = [f for f in ncp.constraints if f.name in PRICE_OF]
    assert families
    distinct = _distinct(i, j, k)
    for fam in families:
        for wrt in (sym.p[i], sym.p[j], sym.p[k], sym.x[i, k], sym.x[j, k], sym.pi[i], sym.pi[j], sym.pi[k],
                    sym.r[q]):
            fast = index_diff(fam.expr, wrt, distinct)
            assert fast == collapse(sp.diff(fam.expr, wrt), distinct), (fam.name, wrt)


def test_gradient_outside_the_grammar_falls_back_to_sympy():
    from decomposition.decompose import _distinct, _UnsupportedError, collapse, gradient, index_diff

    i, j, k = sym.i, sym.j, sym.k
    expr = sym.sqnorm(sym.pi[i] - sym.pi[j]) * sym.p[i]
    with pytest.raises(_UnsupportedError):
        index_diff(expr, sym.pi[i], _distinct(i, j, k))
    assert gradient(expr, sym.pi[i], (i, j, k)) == collapse(sp.diff(expr, sym.pi[i]), _distinct(i, j, k))


def test_clear_symbolic_caches_makes_the_next_compile_cold():
    from decomposition.compile import clear_symbolic_caches

    d = Directive("max_log_rate", ["physical", "transport"])
    first = compile_directive(d, "s3")
    text = first.template
    assert compile_directive(d, "s3").decomposition is first.decomposition  # warm: the cached object
    clear_symbolic_caches()
    again = compile_directive(d, "s3")
    assert again.decomposition is not first.decomposition  # derived again
    assert again.decomposition.subproblem == first.decomposition.subproblem and again.template == text
