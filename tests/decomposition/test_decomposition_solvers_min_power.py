"""min_power node programs: closed form on a hand case, the LP optimum and route brute force on the toy."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linprog

from decomposition.directive import Directive
from decomposition.roles import NodeRole
from decomposition.runtime import run_distributed
from decomposition.solvers import MinPowerSolver, make_node_solver
from decomposition.state import LinkSet, NetworkState
from swarm_env.radio.params import ChannelParams
from swarm_env.scenario import Bounds, Node, Scenario, Session
from swarm_env.scenarios.paper import toy
from swarm_env.units import dbm_to_w

TOY_GAMMA_DB = -3.0  # γ = 5 dB is infeasible on the one-band toy (its best SINR is ≈ 2.4 dB, ρ(DF) > 1)


def hand_case(direct: list[float], cross: np.ndarray, noise: float) -> tuple[Scenario, NetworkState]:
    """Transmitters T0..T(L-1) → receivers R0..; gain[Tm, Rl] = cross[l, m]; links one session each."""
    n_l = len(direct)
    nodes = tuple(Node(f"T{i}", "source", (float(i), 0.0, 2.0), hold=True, p_min_dbm=-80.0, p_max_dbm=40.0)
                  for i in range(n_l)) + tuple(
        Node(f"R{i}", "destination", (float(i), 5.0, 2.0), hold=True) for i in range(n_l))
    sessions = tuple(Session(f"s{i}", f"T{i}", f"R{i}") for i in range(n_l))
    sc = Scenario(name="hand", nodes=nodes, sessions=sessions, bounds=Bounds((-5, -5, 0), (10, 10, 8), "open_sky"),
                  channel=ChannelParams())
    gain = np.full((2 * n_l, 2 * n_l), 1e-16)
    np.fill_diagonal(gain, 0.0)
    for l_idx in range(n_l):
        gain[l_idx, n_l + l_idx] = gain[n_l + l_idx, l_idx] = direct[l_idx]
        for m in range(n_l):
            if m != l_idx:
                gain[m, n_l + l_idx] = gain[n_l + l_idx, m] = cross[l_idx, m]
    next_hop = np.full((n_l, 2 * n_l), -1)
    for i in range(n_l):
        next_hop[i, i] = n_l + i
    state = NetworkState(sc.initial_positions_m(), gain, noise, next_hop, np.ones(n_l, dtype=bool))
    return sc, state


@pytest.mark.parametrize(("direct", "cross", "gamma_db"), [
    ([1e-9, 2e-9], np.array([[0, 1e-10], [3e-10, 0]]), 5.0),
    ([1e-9, 5e-10, 8e-10], np.array([[0, 1e-10, 5e-11], [2e-11, 0, 1e-10], [1e-10, 4e-11, 0]]), 3.0),
])
def test_hand_case_converges_to_the_closed_form(direct, cross, gamma_db):
    noise = 1e-13
    sc, state = hand_case(direct, cross, noise)
    n_l = len(direct)
    gamma = 10 ** (gamma_db / 10)
    d = np.diag(gamma / np.array(direct))
    p_star = np.linalg.solve(np.eye(n_l) - d @ cross, d @ np.full(n_l, noise))  # (I − DF)⁻¹·D·N·1
    roles = [NodeRole(nd.id, i, nd.role, optimizes_power=nd.role == "source", optimizes_location=False)
             for i, nd in enumerate(sc.nodes)]
    directive = Directive(objective="min_power", layers=("physical",), constraints={"min_sinr_db": gamma_db})
    trace = run_distributed(directive, sc, state, roles, iterations=60)
    np.testing.assert_allclose(trace.power_w[-1, :n_l], p_star, rtol=1e-6)
    assert trace.violation[-1] < 1e-6


def toy_roles() -> list[NodeRole]:
    return [NodeRole("A", 0, "source", True, False, (0,), {0: (2, 3)}),
            NodeRole("B", 1, "source", True, False, (1,), {1: (2, 3)}),
            NodeRole("C", 2, "relay", True, False, (), {}, {0: 4, 1: 4}),
            NodeRole("D", 3, "relay", True, False, (), {}, {0: 4, 1: 4}),
            NodeRole("E", 4, "destination", False, False)]


def toy_lp(sc: Scenario, state: NetworkState, gamma: float) -> tuple[float, np.ndarray] | None:
    """min Σ p over the transmitters s.t. G_l p_tx − γ(N + F p)_l ≥ 0, in mW and noise units (HiGHS)."""
    links = LinkSet.from_state(state, sc)
    t = links.transmitters
    a = gamma * links.cross_gain[:, t] / links.noise_w
    for l_idx in range(links.num_links):
        a[l_idx, list(t).index(links.tx[l_idx])] -= links.direct_gain[l_idx] / links.noise_w
    lo, hi = (dbm_to_w(v)[t] * 1e3 for v in sc.power_limits_dbm())
    res = linprog(np.ones(len(t)), A_ub=a * 1e-3, b_ub=-gamma * np.ones(links.num_links),
                  bounds=list(zip(lo, hi, strict=True)), method="highs")
    return (res.fun * 1e-3, res.x * 1e-3) if res.status == 0 else None


def test_toy_min_power_matches_the_lp_and_the_route_brute_force():
    sc = toy()
    state = NetworkState.from_scenario(sc, seed=0)
    gamma = 10 ** (TOY_GAMMA_DB / 10)
    brute = {}
    for a, b in itertools.product((2, 3), (2, 3)):
        table = np.full((2, 5), -1)
        table[0, 0], table[1, 1] = a, b
        table[:, 2] = table[:, 3] = 4
        solved = toy_lp(sc, NetworkState(state.positions_m, state.gain, state.noise_w, table,
                                         state.session_active), gamma)
        if solved is not None:
            brute[(a, b)] = solved[0]
    best = min(brute.values())
    directive = Directive(objective="min_power", layers=("physical", "network"),
                          constraints={"min_sinr_db": TOY_GAMMA_DB}, hold=("A", "B", "E"))
    trace = run_distributed(directive, sc, state, toy_roles(), iterations=200)
    within = np.flatnonzero((np.abs(trace.objective / best - 1) > 0.01) | (trace.violation > 1e-3))
    first = int(within[-1] + 1) if len(within) else 0
    chosen = (int(trace.next_hop[-1][0, 0]), int(trace.next_hop[-1][1, 1]))
    print(f"toy min_power γ={TOY_GAMMA_DB} dB: LP optimum {best * 1e3:.4f} mW via {min(brute, key=brute.get)}, "
          f"distributed {trace.objective[-1] * 1e3:.4f} mW via {chosen}, within 1 % from iteration {first}")
    assert first <= 200
    assert brute[chosen] == pytest.approx(best, rel=1e-9)
    assert trace.objective[-1] == pytest.approx(best, rel=1e-3)
    final = NetworkState(state.positions_m, state.gain, state.noise_w, trace.next_hop[-1], state.session_active)
    sinr = LinkSet.from_state(final, sc).sinr(trace.power_w[-1])
    assert np.all(sinr >= gamma * (1 - 1e-3))


def test_toy_min_power_with_message_loss_still_reaches_the_optimum():
    sc = toy()
    state = NetworkState.from_scenario(sc, seed=0)
    directive = Directive(objective="min_power", layers=("physical", "network"),
                          constraints={"min_sinr_db": TOY_GAMMA_DB})
    trace = run_distributed(directive, sc, state, toy_roles(), iterations=200, message_loss=0.2, seed=1)
    gamma = 10 ** (TOY_GAMMA_DB / 10)
    best = min(v[0] for a, b in itertools.product((2, 3), (2, 3)) if (v := toy_lp(
        sc, NetworkState(state.positions_m, state.gain, state.noise_w,
                         np.array([[a, -1, 4, 4, -1], [-1, b, 4, 4, -1]]), state.session_active), gamma)) is not None)
    assert trace.objective[-1] == pytest.approx(best, rel=0.01)
    assert trace.violation[-1] < 1e-3


def test_toy_motion_moves_relays_within_the_speed_limit_and_keeps_the_sinr():
    sc = toy()
    state = NetworkState.from_scenario(sc, seed=0)
    roles = [NodeRole(r.node_id, r.index, r.role, r.optimizes_power, r.node_id in ("C", "D"), r.optimizes_rate,
                      r.next_hop_candidates, r.fixed_next_hop) for r in toy_roles()]
    directive = Directive(objective="min_power", layers=("motion", "physical", "network"),
                          constraints={"min_sinr_db": TOY_GAMMA_DB}, hold=("A", "B", "E"))
    solver = make_node_solver(directive, roles[2], sc)
    assert isinstance(solver, MinPowerSolver) and solver.optimizes_motion
    fixed = run_distributed(Directive(objective="min_power", layers=("physical", "network"),
                                      constraints={"min_sinr_db": TOY_GAMMA_DB}), sc, state, toy_roles(),
                            iterations=80)
    trace = run_distributed(directive, sc, state, roles, iterations=80)
    steps = np.linalg.norm(np.diff(trace.positions_m, axis=0), axis=2)
    assert np.all(steps <= sc.flight.max_speed_mps * sc.control_period_s + 1e-9)
    assert np.all(trace.positions_m[:, [0, 1, 4]] == state.positions_m[[0, 1, 4]])  # hold-mode nodes stay
    assert np.all(np.isfinite(trace.power_w)) and not trace.failures
    print(f"toy motion: total power {trace.objective[-1] * 1e3:.4f} mW vs {fixed.objective[-1] * 1e3:.4f} mW fixed")
    assert trace.objective[-1] <= fixed.objective[-1] * 1.001
    assert trace.violation[-1] < 1e-2


def test_toy_min_power_agrees_with_the_reference_solver():
    reference = pytest.importorskip("decomposition.reference")
    sc = toy()
    state = NetworkState.from_scenario(sc, seed=0)
    directive = Directive(objective="min_power", layers=("physical", "network"),
                          constraints={"min_sinr_db": TOY_GAMMA_DB})
    combos = []
    for a, b in itertools.product((2, 3), (2, 3)):
        table = np.full((2, 5), -1)
        table[0, 0], table[1, 1] = a, b
        table[:, 2] = table[:, 3] = 4
        combos.append(table)
    sol = reference.solve_centralized(directive, sc, state, route_candidates=combos)
    trace = run_distributed(directive, sc, state, toy_roles(), iterations=200)
    assert trace.objective[-1] == pytest.approx(sol.value, rel=1e-3)
