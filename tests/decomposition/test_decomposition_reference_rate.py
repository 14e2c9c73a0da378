"""Centralized max-log-rate / max-sum-rate reference (SCALE): hand KKT cases, sampling, grid, s3."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

import swarm_env.scenarios as scenarios
from decomposition.directive import Directive
from decomposition.reference import InfeasibleDirective, rate_gap, solve_centralized
from decomposition.reference.large import solve_rates_penalty
from decomposition.reference.log_rate import solve_rates_scale
from decomposition.reference.routes import candidate_next_hops
from decomposition.state import LinkSet, NetworkState
from swarm_env.radio.capacity import fit_gap, shannon_capacity_bps

NOISE = 1e-13
CHANNEL = scenarios.get("toy").channel
SC = scenarios.get("toy")  # only its channel parameters are read by solve_rates_scale
GAP = fit_gap(CHANNEL).gap_linear
W, RB = CHANNEL.capacity_bandwidth_hz, CHANNEL.raw_bit_rate_bps
P_LO, P_HI = 1e-5, 1e-2


def cap(sinr):
    return shannon_capacity_bps(np.asarray(sinr, dtype=float), GAP, CHANNEL)


def make_links(tx, rx, routing, direct, cross_nodes: dict[tuple[int, int], float], n: int) -> LinkSet:
    """cross_nodes[(l, j)] = gain from node j into link l's receiver."""
    f = np.zeros((len(tx), n))
    for (l_idx, j), g in cross_nodes.items():
        f[l_idx, j] = g
    return LinkSet(tx=np.array(tx), rx=np.array(rx), routing=np.array(routing, dtype=float),
                   direct_gain=np.array(direct, dtype=float), cross_gain=f, channel=np.zeros(n, dtype=np.int64),
                   transmitters=np.unique(tx), noise_w=NOISE)


def solve(links: LinkSet, objective="max_log_rate", starts=3):
    n, s = links.cross_gain.shape[1], links.routing.shape[1]
    sol, _ = solve_rates_scale(links, SC, np.full(n, P_LO), np.full(n, P_HI), np.full(s, 1.0), np.full(s, RB),
                               objective, starts=starts, seed=0)
    assert sol.status == "converged"
    return sol


def exact_u(sol, links):
    """U on the exact model: the solver's rates (overload ≤ 1e-5, solver tolerance) shrunk per session
    to its tightest link's capacity share, so the point is exactly feasible."""
    c = cap(links.sinr(sol.power_w))
    load = links.routing @ sol.rate_bps
    assert np.all(load <= c * (1 + 1e-5))
    shrink = np.minimum(1.0, c / load)
    r = np.array([sol.rate_bps[s] * shrink[links.routing[:, s] > 0].min() for s in range(len(sol.rate_bps))])
    assert np.all(links.routing @ r <= c * (1 + 1e-12))
    return float(np.sum(np.log(r)))


@pytest.mark.parametrize("direct", [1e-12, 3e-12, 1e-10])  # uncapped, uncapped, capped at R_b
def test_one_session_one_link_gets_full_power_capacity(direct):
    links = make_links([0], [1], [[1.0]], [direct], {}, 2)
    sol = solve(links)
    expected = float(cap(direct * P_HI / NOISE))
    assert sol.rate_bps[0] == pytest.approx(expected, rel=1e-6)
    if expected < RB:  # KKT: d log r/dr > 0 and c increasing in p ⇒ p = p_max
        assert sol.power_w[0] == pytest.approx(P_HI, rel=1e-6)


def test_two_sessions_share_one_link_equally():
    links = make_links([0], [1], [[1.0, 1.0]], [2e-12], {}, 2)
    sol = solve(links)
    c = float(cap(2e-12 * P_HI / NOISE))
    # KKT: 1/r1 = 1/r2 = λ ⇒ r = c/2 each; U is flat to second order there, so the split is looser than U
    assert sol.rate_bps.sum() == pytest.approx(c, rel=1e-7)
    np.testing.assert_allclose(sol.rate_bps, [c / 2, c / 2], rtol=1e-5)
    assert np.sum(np.log(sol.rate_bps)) == pytest.approx(2 * np.log(c / 2), abs=1e-7)


def test_two_hop_session_balances_its_hops():
    """0→1→2, node 0 interferes at node 2: c1(p0) rises, c2(p0) falls in p0, p1 = p_max; r = max min(c1, c2)."""
    g1, g2, f = 2e-12, 3e-12, 8e-12
    links = make_links([0, 1], [1, 2], [[1.0], [1.0]], [g1, g2], {(1, 0): f}, 3)
    sol = solve(links)
    p0 = np.geomspace(P_LO, P_HI, 200001)
    r = np.minimum(cap(g1 * p0 / NOISE), cap(g2 * P_HI / (NOISE + f * p0)))
    assert sol.rate_bps[0] == pytest.approx(r.max(), rel=1e-4)
    assert sol.power_w[1] == pytest.approx(P_HI, rel=1e-6)


def two_link_u(links: LinkSet, p_db: np.ndarray, objective: str) -> np.ndarray:
    """U at powers (…, 2) in dBm for two single-hop sessions: r_s = c_s(p) is optimal for fixed p."""
    p = 10 ** (np.asarray(p_db) / 10) * 1e-3
    sinr0 = links.direct_gain[0] * p[..., 0] / (NOISE + links.cross_gain[0, 1] * p[..., 1])
    sinr1 = links.direct_gain[1] * p[..., 1] / (NOISE + links.cross_gain[1, 0] * p[..., 0])
    c = np.stack([cap(sinr0), cap(sinr1)], axis=-1)
    return np.sum(np.log(c), axis=-1) if objective == "max_log_rate" else np.sum(c, axis=-1)


def two_links(g: tuple[float, float], f: tuple[float, float]) -> LinkSet:
    # nodes 0, 1 transmit to 2, 3; link 0 hears node 1 with f[0], link 1 hears node 0 with f[1]
    return make_links([0, 1], [2, 3], np.eye(2), list(g), {(0, 1): f[0], (1, 0): f[1]}, 4)


@settings(max_examples=12, deadline=None)
@given(g0=st.floats(5e-13, 5e-12), g1=st.floats(5e-13, 5e-12), f0=st.floats(1e-14, 2e-11), f1=st.floats(1e-14, 2e-11))
def test_scale_beats_random_feasible_points(g0, g1, f0, f1):
    links = two_links((g0, g1), (f0, f1))
    sol = solve(links)
    u = exact_u(sol, links)
    rng = np.random.default_rng(7)
    samples = rng.uniform(-20, 10, size=(4000, 2))
    samples = np.vstack([samples, [[10, 10], [10, -20], [-20, 10], [-20, -20]]])
    # within the solver's tolerance: 1e-6 in U is a 1 ppm geometric-mean rate
    assert u >= two_link_u(links, samples, "max_log_rate").max() - 1e-6


@pytest.mark.parametrize("objective", ["max_log_rate", "max_sum_rate"])
@pytest.mark.parametrize(("g", "f"), [((2e-12, 2e-12), (1e-11, 1e-11)), ((3e-12, 1e-12), (4e-12, 2e-11)),
                                      ((1e-12, 1e-12), (1e-14, 1e-14))])
def test_scale_matches_grid_optimum_two_powers(objective, g, f):
    links = two_links(g, f)
    sol = solve(links, objective)
    value = exact_u(sol, links) if objective == "max_log_rate" else float(np.sum(sol.rate_bps))
    axis = np.linspace(-20, 10, 601)
    grid = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1)
    u = two_link_u(links, grid, objective)
    i, j = np.unravel_index(np.argmax(u), u.shape)
    polish = minimize(lambda x: -two_link_u(links, np.clip(x, -20, 10), objective), [axis[i], axis[j]],
                      method="Nelder-Mead", options={"xatol": 1e-7, "fatol": 1e-12})
    best = max(u.max(), -polish.fun)
    assert value == pytest.approx(best, rel=1e-3)
    if objective == "max_log_rate":  # here SCALE's KKT point is the grid's optimum, not below it
        assert value >= best - 1e-6 * abs(best)


def test_min_rate_infeasible_is_reported():
    sc = scenarios.get("s3")
    state = NetworkState.from_scenario(sc, seed=0)
    with pytest.raises(InfeasibleDirective) as err:
        solve_centralized(Directive(objective="max_log_rate", constraints={"min_rate_bps": 200_000.0}), sc, state)
    assert err.value.constraint == "min_rate_bps"


def test_s3_fixed_routes_converges_and_is_exactly_feasible():
    sc = scenarios.get("s3")
    state = NetworkState.from_scenario(sc, seed=0)
    t0 = time.perf_counter()
    sol = solve_centralized(Directive(objective="max_log_rate"), sc, state)
    elapsed = time.perf_counter() - t0
    assert sol.status == "converged"
    links = LinkSet.from_state(state, sc)
    c = cap(links.sinr(sol.power_w))
    np.testing.assert_allclose(sol.capacity_bps, c, rtol=1e-12)
    assert np.all(links.routing @ sol.rate_bps <= c * (1 + 1e-12))
    assert sol.max_overload <= 1e-6
    assert sol.value == pytest.approx(np.sum(np.log(sol.rate_bps)))
    hist = sol.details["history"]
    assert all(b >= a - 1e-7 for a, b in itertools.pairwise(hist))  # SCALE is monotone
    p_dbm = 10 * np.log10(np.where(sol.power_w > 0, sol.power_w, np.nan) * 1e3)
    print(f"s3 max_log_rate: U = {sol.value:.6f}, rates = {np.round(sol.rate_bps, 1)} bit/s, "
          f"powers = {np.round(p_dbm, 3)} dBm, iterations = {sol.iterations}, {elapsed:.2f} s, links {sol.link_names}")


def test_augmented_lagrangian_agrees_with_cvxpy_on_two_links():
    links = two_links((2e-12, 2e-12), (1e-11, 1e-11))
    n, s = 4, 2
    args = (links, SC, np.full(n, P_LO), np.full(n, P_HI), np.full(s, 1.0), np.full(s, RB), "max_log_rate")
    ref, _ = solve_rates_scale(*args, starts=1)
    big, _ = solve_rates_penalty(*args, starts=1)
    assert big.status == "converged"
    assert exact_u(big, links) == pytest.approx(exact_u(ref, links), abs=1e-5)


@pytest.mark.slow
def test_s3_penalty_solver_agrees_with_cvxpy():
    sc = scenarios.get("s3")
    state = NetworkState.from_scenario(sc, seed=0)
    ref = solve_centralized(Directive(objective="max_log_rate"), sc, state, starts=1)
    big = solve_centralized(Directive(objective="max_log_rate"), sc, state, starts=1, large_links=0)
    assert "L-BFGS-B" in big.method
    assert big.value == pytest.approx(ref.value, abs=1e-4)
    assert big.max_overload <= 1e-4


def test_toy_max_log_rate_over_routes_is_best_of_combinations():
    sc = scenarios.get("toy")
    state = NetworkState.from_scenario(sc, seed=0)
    d = Directive(objective="max_log_rate", layers=["physical", "transport", "network"])
    sol = solve_centralized(d, sc, state, starts=1)
    values = [solve_centralized(Directive(objective="max_log_rate"), sc,
                                NetworkState(state.positions_m, state.gain, state.noise_w, t, state.session_active),
                                starts=1).value for t in candidate_next_hops(d, sc, state)]
    assert sol.value == pytest.approx(max(values), abs=1e-9)


def test_s3_route_enumeration_never_loses_to_the_min_hop_routes():
    sc = scenarios.get("s3")
    state = NetworkState.from_scenario(sc, seed=0)
    d = Directive(objective="max_log_rate", layers=["physical", "transport", "network"])
    tables = [state.next_hop, *candidate_next_hops(d, sc, state, k=3)]
    fixed = solve_centralized(Directive(objective="max_log_rate"), sc, state, starts=1)
    best = solve_centralized(d, sc, state, starts=1, route_candidates=tables)
    assert best.value >= fixed.value - 1e-9
    assert f"best of {len(tables)} route combinations" in best.method
    src, dst = sc.session_endpoints()
    for s in range(2):  # the chosen table routes every session from its source to its destination
        node, hops = int(src[s]), 0
        while node != dst[s]:
            node, hops = int(best.next_hop[s, node]), hops + 1
            assert node >= 0 and hops <= 4


def test_toy_max_log_rate_motion_never_loses_and_holds_the_held():
    sc = scenarios.get("toy")
    state = NetworkState.from_scenario(sc, seed=0)
    fixed = solve_centralized(Directive(objective="max_log_rate"), sc, state, starts=1)
    d = Directive(objective="max_log_rate", layers=["physical", "transport", "motion"], hold=["A", "B", "E"])
    moved = solve_centralized(d, sc, state, starts=1, motion_rounds=1)
    assert moved.value >= fixed.value - 1e-6
    np.testing.assert_array_equal(moved.positions_m[[0, 1, 4]], state.positions_m[[0, 1, 4]])
    # the reported point is exact-model feasible at the reported positions
    links = LinkSet.from_state(NetworkState.from_scenario(sc, seed=0, positions_m=moved.positions_m,
                                                          next_hop=moved.next_hop), sc)
    c = cap(links.sinr(moved.power_w))
    assert np.all(links.routing @ moved.rate_bps <= c * (1 + 1e-9))
    assert moved.value == pytest.approx(np.sum(np.log(moved.rate_bps)))


def test_rate_gap_is_the_geometric_mean_shortfall():
    sc = scenarios.get("s3")
    ref = solve_centralized(Directive(objective="max_log_rate"), sc, NetworkState.from_scenario(sc, seed=0), starts=1)
    assert rate_gap(ref, ref.rate_bps) == pytest.approx(0.0, abs=1e-12)
    assert rate_gap(ref, ref.rate_bps / 1.02) == pytest.approx(0.02, rel=1e-9)
    assert rate_gap(ref, ref.rate_bps * np.array([1 / 1.21, 1.0])) == pytest.approx(0.1, rel=1e-9)  # √1.21 − 1


def test_inactive_session_gets_no_rate_and_stays_out_of_u():
    sc = scenarios.get("s3")
    both = NetworkState.from_scenario(sc, seed=0)
    one = NetworkState(both.positions_m, both.gain, both.noise_w, both.next_hop, np.array([True, False]))
    sol = solve_centralized(Directive(objective="max_log_rate"), sc, one, starts=1)
    assert sol.rate_bps[1] == 0.0
    assert sol.value == pytest.approx(np.log(sol.rate_bps[0]))
    links = LinkSet.from_state(one, sc)
    assert sol.rate_bps[0] == pytest.approx(cap(links.sinr(sol.power_w)).min(), rel=1e-5)  # alone: its bottleneck
