"""Centralized min-power reference: LP vs closed form, Foschini–Miljanic, cvxpy GP; infeasibility; toy routes."""

from __future__ import annotations

import itertools

import cvxpy as cp
import numpy as np
import pytest

import swarm_env.scenarios as scenarios
from decomposition.directive import Directive
from decomposition.reference import InfeasibleDirective, solve_centralized, solve_min_power_lp
from decomposition.reference.motion import GainModel
from decomposition.reference.routes import candidate_next_hops
from decomposition.state import LinkSet, NetworkState
from swarm_env.network.routing import trace_session_paths

NOISE = 1e-13


def hand_links(direct: list[float], cross: np.ndarray) -> LinkSet:
    """Links l: node l → node L+l, one session each; cross[l, m] = gain from link m's transmitter to rx_l."""
    n_l = len(direct)
    n = 2 * n_l
    f = np.zeros((n_l, n))
    f[:, :n_l] = cross
    np.fill_diagonal(f[:, :n_l], 0.0)
    return LinkSet(tx=np.arange(n_l), rx=np.arange(n_l) + n_l, routing=np.eye(n_l), direct_gain=np.array(direct),
                   cross_gain=f, channel=np.zeros(n, dtype=np.int64), transmitters=np.arange(n_l), noise_w=NOISE)


def names(n_l: int) -> tuple[str, ...]:
    return tuple(f"T{i}->R{i}" for i in range(n_l))


def node_ids(n_l: int) -> tuple[str, ...]:
    return tuple(f"T{i}" for i in range(n_l)) + tuple(f"R{i}" for i in range(n_l))


CASES = [
    ([1e-9, 2e-9], np.array([[0, 1e-10], [3e-10, 0]]), np.array([4.0, 2.0])),
    ([1e-9, 5e-10, 8e-10], np.array([[0, 1e-10, 5e-11], [2e-11, 0, 1e-10], [1e-10, 4e-11, 0]]),
     np.array([3.0, 2.5, 2.0])),
]


@pytest.mark.parametrize(("direct", "cross", "gamma"), CASES)
def test_lp_matches_closed_form_fm_and_gp(direct, cross, gamma):
    links = hand_links(direct, cross)
    n_l = len(direct)
    lo, hi = np.full(2 * n_l, 1e-12), np.full(2 * n_l, 1.0)  # bounds inactive
    p_lp = solve_min_power_lp(links, gamma, lo, hi, names(n_l), node_ids(n_l))[:n_l]

    # closed form p* = (I − DF)⁻¹·D·N·1, written out here
    d = np.diag(gamma / np.array(direct))
    p_cf = np.linalg.solve(np.eye(n_l) - d @ cross, d @ np.full(n_l, NOISE))
    np.testing.assert_allclose(p_lp, p_cf, rtol=1e-6)

    # Foschini–Miljanic: p ← D·(N + F·p), from zero, to convergence
    p_fm = np.zeros(n_l)
    for _ in range(2000):
        p_fm = d @ (NOISE + cross @ p_fm)
    np.testing.assert_allclose(p_lp, p_fm, rtol=1e-6)

    # cvxpy GP on the posynomial form γ_l·(N + Σ F q)/(g_l·q_l) ≤ 1, in units of p_ref = 1 mW over N
    q = cp.Variable(n_l, pos=True)
    scale = 1e-3 / NOISE
    cons = [gamma[i] * (1.0 + sum(cross[i, j] * scale * q[j] for j in range(n_l) if j != i))
            / (direct[i] * scale * q[i]) <= 1 for i in range(n_l)]
    cp.Problem(cp.Minimize(cp.sum(q)), cons).solve(gp=True)
    np.testing.assert_allclose(p_lp, q.value * 1e-3, rtol=1e-5)

    sinr = links.sinr(np.concatenate([p_lp, np.zeros(n_l)]))
    np.testing.assert_allclose(sinr, gamma, rtol=1e-6)


def test_lower_bound_active_matches_floored_fixed_point():
    """With p ≥ p_min the least feasible vector is the fixed point of p ← max(p_min, D·(N + F·p))."""
    direct, cross = np.array([1e-9, 2e-9]), np.array([[0, 1e-10], [3e-10, 0]])
    links = hand_links(list(direct), cross)
    gamma = np.array([4.0, 2.0])
    lo = np.full(4, 3e-4)  # between the two unboxed optimal powers
    p = solve_min_power_lp(links, gamma, lo, np.full(4, 1.0), names(2), node_ids(2))
    q = lo[:2].copy()
    for _ in range(2000):
        q = np.maximum(lo[:2], gamma / direct * (NOISE + cross @ q))
    np.testing.assert_allclose(p[:2], q, rtol=1e-6)
    assert p[0] > lo[0] * 1.01 and p[1] == pytest.approx(lo[1], rel=1e-9)  # one floor active, one not
    assert np.all(links.sinr(p) >= gamma * (1 - 1e-7))


def test_infeasible_gamma_names_links_and_gamma():
    links = hand_links([1e-9, 1e-9], np.array([[0, 5e-10], [5e-10, 0]]))  # ρ(DF) = γ·0.5
    gamma = np.full(2, 10 ** 0.5)  # 5 dB ⇒ ρ = 1.58
    with pytest.raises(InfeasibleDirective) as err:
        solve_min_power_lp(links, gamma, np.full(4, 1e-12), np.full(4, 1.0), names(2), node_ids(2))
    assert set(err.value.links) == {"T0->R0", "T1->R1"}
    assert err.value.constraint == "min_sinr_db"
    assert err.value.value == pytest.approx(5.0)
    assert "T0->R0" in str(err.value) and "5.00 dB" in str(err.value) and "ρ(DF)" in str(err.value)


def test_infeasible_within_power_box_names_the_node():
    # feasible without bounds (ρ < 1) but link 1 needs more than p_max
    links = hand_links([1e-9, 1e-12], np.array([[0, 1e-13], [1e-14, 0]]))
    gamma = np.array([2.0, 2.0])
    hi = np.array([1.0, 1e-2, 1.0, 1.0])
    with pytest.raises(InfeasibleDirective) as err:
        solve_min_power_lp(links, gamma, np.full(4, 1e-12), hi, names(2), node_ids(2))
    assert "T1->R1" in err.value.links
    assert "power box" in str(err.value) or "p_max" in str(err.value)


def toy_table(relay_a: int, relay_b: int) -> np.ndarray:
    """A→relay_a→E, B→relay_b→E (toy indices A0 B1 C2 D3 E4)."""
    t = np.full((2, 5), -1)
    t[0, 0], t[0, relay_a] = relay_a, 4
    t[1, 1], t[1, relay_b] = relay_b, 4
    return t


PAPER_COMBOS = [toy_table(a, b) for a, b in itertools.product((2, 3), (2, 3))]


def test_toy_route_enumeration_matches_brute_force():
    sc = scenarios.get("toy")
    state = NetworkState.from_scenario(sc, seed=0)
    d = Directive(objective="min_power", layers=["physical", "network"], constraints={"min_sinr_db": -3.0})
    sol = solve_centralized(d, sc, state, route_candidates=PAPER_COMBOS)
    brute = {}
    for table in PAPER_COMBOS:
        try:
            one = solve_centralized(Directive(objective="min_power", constraints={"min_sinr_db": -3.0}), sc,
                                    NetworkState(state.positions_m, state.gain, state.noise_w, table,
                                                 state.session_active))
        except InfeasibleDirective:
            continue
        brute[tuple(table[s, s] for s in range(2))] = one.value
    assert len(brute) >= 2
    assert sol.value == pytest.approx(min(brute.values()), rel=1e-9)
    chosen = (int(sol.next_hop[0, 0]), int(sol.next_hop[1, 1]))
    assert brute[chosen] == pytest.approx(min(brute.values()), rel=1e-9)
    assert chosen[0] == chosen[1]  # both sessions through one relay: a single co-channel hop into E
    assert np.all(sol.sinr >= 10 ** -0.3 * (1 - 1e-7))
    print(f"toy min_power γ=-3 dB: {sol.value * 1e3:.4f} mW via {sol.link_names}")


def test_toy_at_5db_is_infeasible_on_every_route():
    """K = 1: E hears both relays (or one relay hears both sources) co-channel, so two links into one
    receiver need γ² < 1 — no route combination meets 5 dB."""
    sc = scenarios.get("toy")
    state = NetworkState.from_scenario(sc, seed=0)
    d = Directive(objective="min_power", layers=["physical", "network"], constraints={"min_sinr_db": 5.0})
    with pytest.raises(InfeasibleDirective) as err:
        solve_centralized(d, sc, state, route_candidates=PAPER_COMBOS)
    assert "all 4 route combinations infeasible" in str(err.value)
    assert err.value.links and all("->" in name for name in err.value.links)
    assert err.value.value == pytest.approx(5.0)


def test_per_node_override_raises_only_that_link():
    sc = scenarios.get("toy")
    state = NetworkState.from_scenario(sc, seed=0, next_hop=toy_table(2, 3))
    base = solve_centralized(Directive(objective="min_power", constraints={"min_sinr_db": -6.0}), sc, state)
    over = solve_centralized(Directive(objective="min_power",
                                       constraints={"min_sinr_db": -6.0, "nodes": {"A": {"min_sinr_db": -4.0}}}),
                             sc, state)
    sinr_db = dict(zip(over.link_names, 10 * np.log10(over.sinr), strict=True))
    assert sinr_db["A->C"] == pytest.approx(-4.0, abs=1e-6)
    assert sinr_db["B->D"] == pytest.approx(-6.0, abs=1e-6)
    assert over.value > base.value


def test_route_candidates_in_range_and_bounded():
    sc = scenarios.get("toy")
    state = NetworkState.from_scenario(sc, seed=0)
    src, dst = sc.session_endpoints()
    tables = candidate_next_hops(Directive(), sc, state, max_hops=4, max_combinations=3)
    assert len(tables) == 3
    for table in tables:
        for path in trace_session_paths(table, src, dst):
            assert path is not None and len(path) - 1 <= 4
            assert all(sc.nodes[i].role == "relay" for i in path[1:-1])


def test_toy_motion_improves_and_respects_region():
    sc = scenarios.get("toy")
    state = NetworkState.from_scenario(sc, seed=0, next_hop=toy_table(2, 3))
    d = Directive(objective="min_power", layers=["physical", "motion"], constraints={"min_sinr_db": -6.0},
                  hold=["A", "B", "E"])
    fixed = solve_centralized(Directive(objective="min_power", constraints={"min_sinr_db": -6.0}), sc, state)
    moved = solve_centralized(d, sc, state, starts=1, motion_rounds=1)
    assert moved.value <= fixed.value * (1 + 1e-9)
    np.testing.assert_array_equal(moved.positions_m[[0, 1, 4]], state.positions_m[[0, 1, 4]])
    free = moved.positions_m[[2, 3]]
    assert np.all(free[:, 2] >= 1.0 - 1e-9) and np.all(free[:, 2] <= 6.0 + 1e-9)
    dists = np.linalg.norm(moved.positions_m[:, None] - moved.positions_m[None], axis=-1)[np.triu_indices(5, 1)]
    assert dists.min() >= 1.0 - 1e-6
    assert "best known" in moved.method
    assert np.all(moved.sinr >= 10 ** -0.6 * (1 - 1e-6))


def test_link_too_weak_even_without_interference_is_named():
    links = hand_links([1e-9, 1e-14], np.array([[0, 1e-13], [1e-13, 0]]))  # link 1: SNR at 1 W is −10 dB
    with pytest.raises(InfeasibleDirective) as err:
        solve_min_power_lp(links, np.array([2.0, 2.0]), np.full(4, 1e-12), np.full(4, 1.0), names(2), node_ids(2))
    assert err.value.links == ("T1->R1",)
    assert "without interference" in str(err.value)


def test_motion_gain_model_keeps_the_states_shadowing():
    """A state drawn with another shadowing seed: the gain model rescales the state's own gains by the
    distance law, so at the state's positions it reproduces them exactly."""
    sc = scenarios.get("s3")  # σ = 2 dB shadowing
    state = NetworkState.from_scenario(sc, seed=5)
    model = GainModel(sc, state, seed=0)
    assert model.model is None  # the seed-0 radio model does not reproduce seed-5 gains
    np.testing.assert_allclose(model.gain(state.positions_m), state.gain, rtol=1e-6)
    moved = state.positions_m.copy()
    moved[2, 0] += 3.0  # R1 3 m further from S1 (13 → 16 m): G ∝ d^−2.2
    ratio = model.gain(moved)[0, 2] / state.gain[0, 2]
    d0, d1 = np.linalg.norm(state.positions_m[2] - state.positions_m[0]), np.linalg.norm(moved[2] - moved[0])
    assert ratio == pytest.approx((d1 / d0) ** -2.2, rel=1e-5)
    same = GainModel(sc, NetworkState.from_scenario(sc, seed=0), seed=0)
    assert same.model is not None
    same.close()


def test_link_without_floor_is_unconstrained():
    """γ only on link 0: link 1's transmitter sits at p_min and link 0 meets its floor against it."""
    links = hand_links([1e-9, 2e-9], np.array([[0, 1e-10], [3e-10, 0]]))
    lo = np.full(4, 1e-6)
    p = solve_min_power_lp(links, np.array([4.0, 0.0]), lo, np.full(4, 1.0), names(2), node_ids(2))
    assert p[1] == pytest.approx(1e-6, rel=1e-9)
    assert links.sinr(p)[0] == pytest.approx(4.0, rel=1e-7)
