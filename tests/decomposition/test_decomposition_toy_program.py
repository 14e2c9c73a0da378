"""The paper's §II-D toy, compiled: variables, coupling graph, gradients, per-role programs (hand-checked)."""

from __future__ import annotations

import re

import pytest
import sympy as sp

from decomposition import symbols as sym
from decomposition.compile import compile, compile_directive
from decomposition.decompose import at_iterate, theta_gradient_blocks
from decomposition.directive import Directive
from decomposition.keywords import KEYWORDS, keyword
from decomposition.ncp import theta

TOY = Directive("min_power", ["motion", "physical", "network"], constraints={"min_sinr_db": 10.0},
                hold=["A", "B", "E"])


@pytest.fixture(scope="module")
def program():
    return compile_directive(TOY, "toy")


def test_compile_alias():
    assert compile is compile_directive


def test_variables_and_owners(program):
    expected = {
        "p[A]": ("A", "physical"), "p[B]": ("B", "physical"), "p[C]": ("C", "physical"), "p[D]": ("D", "physical"),
        "x[A,C]": ("A", "network"), "x[A,D]": ("A", "network"), "x[B,C]": ("B", "network"),
        "x[B,D]": ("B", "network"), "pi[C]": ("C", "motion"), "pi[D]": ("D", "motion"),
    }
    assert {n: (v.owner, v.layer) for n, v in program.variables.items()} == expected


def test_parameters_and_why(program):
    par = program.parameters
    assert par["p[E]"].kind == "silent" and par["p[E]"].value == 0.0  # E never transmits (MATH.md P3)
    assert {par[f"pi[{n}]"].kind for n in "ABE"} == {"held"}
    assert par["x[C,E]"].kind == "fixed_route" and par["x[C,E]"].value == 1.0
    assert par["x[D,E]"].kind == "fixed_route"
    assert par["N[]"].kind == "measured" and par["gamma[]"].kind == "fixed"
    assert par["G[A,C]"].kind == "measured" and par["G[A,C]"].value > 0
    assert par["G[B,C]"].kind == "measured"  # B interferes at C
    assert {par["r[A-E]"].kind, par["r[B-E]"].kind} == {"excluded_layer"}


# the toy's coupling edges, derived by hand from θ_ik over the links AC, AD, BC, BD, CE, DE
# (own variables of a link pairwise, and each with the interferers' p_m, π_m) and the C-D separation
VERTICAL = {("p[A]", "x[A,C]"), ("p[A]", "x[A,D]"), ("p[B]", "x[B,C]"), ("p[B]", "x[B,D]"),
            ("p[C]", "pi[C]"), ("p[D]", "pi[D]")}
HORIZONTAL = {
    ("p[A]", "p[B]"), ("p[A]", "p[C]"), ("p[A]", "p[D]"), ("p[A]", "pi[C]"), ("p[A]", "pi[D]"),
    ("p[A]", "x[B,C]"), ("p[A]", "x[B,D]"),
    ("p[B]", "p[C]"), ("p[B]", "p[D]"), ("p[B]", "pi[C]"), ("p[B]", "pi[D]"), ("p[B]", "x[A,C]"),
    ("p[B]", "x[A,D]"),
    ("p[C]", "p[D]"), ("p[C]", "pi[D]"), ("p[C]", "x[A,D]"), ("p[C]", "x[B,D]"),
    ("p[D]", "pi[C]"), ("p[D]", "x[A,C]"), ("p[D]", "x[B,C]"),
    ("pi[C]", "pi[D]"), ("pi[C]", "x[A,C]"), ("pi[C]", "x[A,D]"), ("pi[C]", "x[B,C]"), ("pi[C]", "x[B,D]"),
    ("pi[D]", "x[A,C]"), ("pi[D]", "x[A,D]"), ("pi[D]", "x[B,C]"), ("pi[D]", "x[B,D]"),
}


def test_coupling_graph_edges_by_hand(program):
    g = program.coupling_graph
    got = {tuple(sorted((a, b))): d["kind"] for a, b, d in g.edges(data=True)}
    want = {tuple(sorted(e)): "vertical" for e in VERTICAL} | {tuple(sorted(e)): "horizontal" for e in HORIZONTAL}
    assert got == want
    # x_AC with x_AD and x_BC with x_BD (Σ_k x_ik = 1) stay inside one node's layer
    assert g.graph["local_couplings"] == 2


def test_coupling_graph_paper_examples(program):
    g = program.coupling_graph
    # §II-D: the power of transmitter C is coupled with its own location and the receiver's ...
    assert g.edges["p[C]", "pi[C]"]["kind"] == "vertical"
    assert "sinr[C,E]" in g.edges["p[C]", "pi[C]"]["instances"]
    # ... with A's link to C through C's location (the receiver of θ_AC)
    assert "sinr[A,C]" in g.edges["p[A]", "pi[C]"]["instances"]
    # interference: p_A with p_B, horizontal, through θ_AC and the other links
    assert g.edges["p[A]", "p[B]"]["kind"] == "horizontal"
    assert {"sinr[A,C]", "sinr[B,D]"} <= set(g.edges["p[A]", "p[B]"]["instances"])
    # routing with power, vertical, at the same node
    assert g.edges["x[A,C]", "p[A]"]["kind"] == "vertical"
    assert g.edges["pi[C]", "pi[D]"]["constraints"] == {"sinr", "separation"}
    for _, data in g.nodes(data=True):
        assert data["node"] in "ABCD" and data["layer"] in ("motion", "physical", "network")
    assert "pi[A]" not in g and "p[E]" not in g


def test_draw_coupling_graph(program, tmp_path):
    path = program.draw_coupling_graph(tmp_path / "toy.png")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_theta_gradient_matches_math_md():
    i, j, k, m = sym.i, sym.j, sym.k, sym.m
    p, x, pi, chi, G, gamma, N = sym.p, sym.x, sym.pi, sym.chi, sym.G, sym.gamma, sym.N
    interference = sp.Sum(chi[i, k, m] * G(pi[m], pi[k]) * p[m], (m, 0, sym.n_nodes - 1))
    expected = {
        "p_i": G(pi[i], pi[k]),
        "p_j": -x[i, k] * gamma * chi[i, k, j] * G(pi[j], pi[k]),
        "x_ik": -gamma * (N + interference),
        "pi_i": p[i] * sp.Derivative(G(pi[i], pi[k]), pi[i]),
        "pi_j": -x[i, k] * gamma * chi[i, k, j] * p[j] * sp.Derivative(G(pi[j], pi[k]), pi[j]),
        "pi_k": p[i] * sp.Derivative(G(pi[i], pi[k]), pi[k]) - x[i, k] * gamma * sp.Sum(
            chi[i, k, m] * p[m] * sp.Derivative(G(pi[m], pi[k]), pi[k]), (m, 0, sym.n_nodes - 1)),
    }
    blocks = theta_gradient_blocks()
    assert set(blocks) == set(expected)
    for name, want in expected.items():
        assert sp.expand(blocks[name] - want) == 0, name


def test_theta_gradient_numerically_on_three_nodes():
    """∂θ_01/∂p_2 of the generic block equals the derivative of θ written out for n = 3 (χ = 1)."""
    gk = sp.symbols("g0:3")  # G(π_m, π_1)
    p0, p2, x01 = sp.symbols("p0 p2 x01")
    theta = gk[0] * p0 - x01 * sym.gamma * (sym.N + gk[2] * p2)
    block = theta_gradient_blocks()["p_j"]
    reps = {sym.x[sym.i, sym.k]: x01, sym.chi[sym.i, sym.k, sym.j]: 1, sym.G(sym.pi[sym.j], sym.pi[sym.k]): gk[2]}
    assert sp.simplify(block.xreplace(reps) - sp.diff(theta, p2)) == 0


def test_template_is_node_independent(program):
    text = program.template
    for kw in ("opt_var.phy", "opt_var.net.nextHop.isRouteActive", "opt_var.loc", "MSG.lambda", "HW.min_snr",
               "HW.location", "HW.p_max", "MSR.noise", "MSR.gain", "NET.candidates"):
        assert kw in text, kw
    assert not re.search(r"\b[A-E]\b", text), "the template names no node"
    used = set(re.findall(r"\b(?:opt_var|HW|MSR|NET|MSG)\.[A-Za-z_.]+[A-Za-z_]", text))
    for name in used:
        keyword(name)  # every keyword used is documented in the library
    assert all(kw.resolves_to for kw in KEYWORDS.values())


def test_every_keyword_of_every_node_program_is_documented(program):
    s1 = compile_directive(Directive("max_log_rate", ["physical", "transport", "network"]), "s1")
    texts = [p.text for p in program.instantiate_all().values()] + [p.text for p in s1.instantiate_all().values()]
    used = set()
    for text in texts:
        used |= set(re.findall(r"\b(?:opt_var|HW|MSR|NET|MSG)\.[A-Za-z_.]+[A-Za-z_]", text))
    assert {"NET.destination", "MSG.mu", "opt_var.rate"} <= used
    for name in used:
        keyword(name)


def _section(text: str, start: str, end: str) -> str:
    return text.split(start, 1)[1].split(end, 1)[0]


def test_source_a_in_hold_mode_chooses_between_c_and_d(program):
    prog = program.instantiate("A")
    body = prog.text.split("variables:", 1)[1]
    assert "opt_var.loc" not in body
    assert "HW.location = (0.0, 0.0, 3.0)" in prog.text
    assert "opt_var.net.nextHop.isRouteActive ∈ {x[A,C], x[A,D]}" in prog.text
    assert "NET.candidates = {C, D}" in prog.text
    assert "opt_var.phy" in _section(prog.text, "variables:", "minimize:")
    assert prog.role.optimizes_location is False and prog.role.optimizes_power is True
    assert prog.role.next_hop_candidates == {0: (2, 3)} and prog.role.fixed_next_hop == {}
    assert prog.variables == ("p[A]", "x[A,C]", "x[A,D]")
    assert set(prog.messages_in["MSG.lambda"]) >= {"C", "D"}
    assert prog.messages_in["MSG.intf"] == ("C", "D")
    assert "price update" not in prog.text  # A receives no link, so it updates no price
    assert prog.messages_out["MSG.route"] == ("C", "D")


def test_relay_c_forwards_to_e_without_routing_variables(program):
    prog = program.instantiate("C")
    assert "opt_var.net" not in prog.text
    assert "NET.destination = E" in prog.text
    assert "opt_var.loc" in _section(prog.text, "variables:", "minimize:")
    assert "speed:" in prog.text and "separation:" in prog.text
    assert prog.role.fixed_next_hop == {0: 4, 1: 4} and prog.role.next_hop_candidates == {}
    assert prog.role.optimizes_location is True
    assert prog.variables == ("p[C]", "pi[C]")
    # C prices its incoming links AC and BC: λ goes to A, B and to D, whose signal interferes at C
    assert "MSG.lambda[j,self] :=" in prog.text
    assert prog.messages_out["MSG.lambda"] == ("A", "B", "D")
    assert prog.messages_out["MSG.intf"] == ("A", "B")
    assert prog.messages_in["MSG.lambda"] == ("D", "E")


def test_destination_e_only_updates_prices(program):
    prog = program.instantiate("E")
    assert "opt_var" not in prog.text.split("variables:", 1)[1].split("price update", 1)[0]
    assert "MSG.lambda[j,self] :=" in prog.text
    assert "(nothing: the node optimizes no variable)" in prog.text


def test_subproblem_of_a_is_in_a_variables_only(program):
    expr = program.subproblems["A"]
    own = {a for a in expr.atoms(sp.Indexed) if str(a.base.label) in sym.VARIABLE_BASES}
    assert own and all(a.indices[0] == 0 for a in own)  # A is node 0
    assert {str(a.base.label) for a in own} == {"p", "x"}
    assert len(program.subproblems) == 5


def test_dual_update_is_projected_with_diminishing_step(program):
    upd = program.decomposition.price_updates["sinr"]
    assert isinstance(upd, sym.positive_part)  # [λ − α(t) θ̃]⁺
    want = sym.lam[sym.i, sym.k] - sym.alpha / sp.sqrt(sym.t_iter) * at_iterate(theta(sym.i, sym.k))
    assert sp.expand(upd.args[0] - want) == 0
    assert float(sym.positive_part(sp.Integer(-3)).evalf()) == 0.0
    assert float(sym.positive_part(sp.Integer(2)).evalf()) == 2.0
    kws = {m.keyword for m in program.messages}
    assert {"MSG.lambda", "MSG.intf"} <= kws


def test_recompile_changes_every_node_program(program):
    static = program.recompile(Directive("min_power", ["physical", "network"], constraints={"min_sinr_db": 10.0}))
    progs = static.instantiate_all()
    assert set(progs) == {"A", "B", "C", "D", "E"}
    assert all("opt_var.loc" not in p.text.split("variables:", 1)[1] for p in progs.values())
    assert "pi[C]" not in static.variables and static.parameters["pi[C]"].kind == "excluded_layer"


def test_node_solver_is_built_from_the_program(program):
    solver = program.instantiate("A").solver()
    assert solver is not None
