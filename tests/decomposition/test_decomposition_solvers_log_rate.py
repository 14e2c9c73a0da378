"""max_log_rate node programs on Scenario 3 against an independent centralized optimum."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from decomposition.directive import Directive
from decomposition.roles import NodeRole
from decomposition.runtime import gap_metric, run_distributed
from decomposition.solvers import LogRateSolver, make_node_solver
from decomposition.state import LinkSet, NetworkState
from swarm_env.scenarios.paper import s3
from swarm_env.units import dbm_to_w

DIRECTIVE = Directive(objective="max_log_rate", layers=("physical", "transport"))


@pytest.fixture(scope="module")
def setup():
    scenario = s3()
    state = NetworkState.from_scenario(scenario, seed=0)
    src, _ = scenario.session_endpoints()
    roles = [NodeRole(node.id, i, node.role, optimizes_power=True, optimizes_location=False,
                      optimizes_rate=tuple(int(s) for s in np.flatnonzero(src == i)))
             for i, node in enumerate(scenario.nodes)]
    return scenario, state, roles


def centralized_optimum(scenario, state) -> float:
    """max Σ log r over (ln r, ln p) with SLSQP from several starts, written from the model directly.

    Capacity c_l = min(W·log2(1 + SINR_l/Γ), R_b) as two smooth constraints; SINR from the gains and
    noise of the state (not through the code under test, apart from the LinkSet's link list).
    """
    from swarm_env.radio.capacity import fit_gap

    links = LinkSet.from_state(state, scenario)
    gap = fit_gap(scenario.channel).gap_linear
    w, rb = scenario.channel.capacity_bandwidth_hz, scenario.channel.raw_bit_rate_bps
    lo_dbm, hi_dbm = scenario.power_limits_dbm()
    lo, hi = np.log(dbm_to_w(lo_dbm)), np.log(dbm_to_w(hi_dbm))
    tx = links.transmitters
    s = links.routing.shape[1]
    gain = state.gain

    def sinr(p):
        out = []
        for a, b in zip(links.tx, links.rx, strict=True):
            interf = sum(gain[j, b] * p[j] * (1.0 if links.channel[j] == links.channel[a] else
                                              (1e-3 if abs(links.channel[j] - links.channel[a]) == 1 else 0.0))
                         for j in tx if j not in (a, b))
            out.append(gain[a, b] * p[a] / (state.noise_w + interf))
        return np.array(out)

    def unpack(x):
        p = np.exp(lo.copy())
        p[tx] = np.exp(x[s:])
        return np.exp(x[:s]), p

    def cons(x):
        r, p = unpack(x)
        load = links.routing @ r
        return np.concatenate([(w * np.log2(1 + sinr(p) / gap) - load) / 1e4, (rb - load) / 1e4])

    rng = np.random.default_rng(0)
    best = -np.inf
    bounds = [(np.log(1e3), np.log(2.5e5))] * s + list(zip(lo[tx], hi[tx], strict=True))
    for _ in range(8):
        x0 = np.concatenate([np.log(rng.uniform(1e3, 5e4, s)), rng.uniform(lo[tx], hi[tx])])
        res = minimize(lambda x: -np.sum(x[:s]), x0, method="SLSQP", bounds=bounds,
                       constraints=[{"type": "ineq", "fun": cons}], options={"maxiter": 500, "ftol": 1e-12})
        if res.success and np.min(cons(res.x)) > -1e-6:
            best = max(best, -res.fun)
    return best


@pytest.fixture(scope="module")
def optimum(setup):
    scenario, state, _ = setup
    return centralized_optimum(scenario, state)


def iterations_to(trace, optimum, tol=0.01) -> int:
    gaps = np.array([gap_metric(u, optimum, 2) for u in trace.delivered_objective])
    bad = np.flatnonzero((gaps > tol) | (trace.violation > tol))
    return int(bad[-1] + 1) if len(bad) else 0


def test_s3_max_log_rate_reaches_one_percent_of_the_centralized_optimum(setup, optimum):
    scenario, state, roles = setup
    trace = run_distributed(DIRECTIVE, scenario, state, roles, iterations=200)
    k = iterations_to(trace, optimum)
    print(f"s3 max_log_rate: U* = {optimum:.4f}, 1 % from iteration {k}, final gap "
          f"{gap_metric(trace.delivered_objective[-1], optimum, 2):.2e}, "
          f"{1e3 * np.mean(trace.iteration_time_s):.2f} ms/iteration")
    assert k <= 100
    assert gap_metric(trace.delivered_objective[-1], optimum, 2) < 0.005
    assert trace.violation[-1] < 0.005
    assert np.all(np.isfinite(trace.power_w)) and not trace.failures


def test_s3_with_twenty_percent_message_loss_still_converges(setup, optimum):
    scenario, state, roles = setup
    trace = run_distributed(DIRECTIVE, scenario, state, roles, iterations=200, message_loss=0.2, seed=3)
    k = iterations_to(trace, optimum)
    final = gap_metric(trace.delivered_objective[-1], optimum, 2)
    print(f"s3 20 % loss: 1 % from iteration {k}, final gap {final:.2e}")
    assert k <= 150
    assert gap_metric(trace.delivered_objective[-1], optimum, 2) < 0.01


def test_s3_from_low_power_start_approaches_the_optimum(setup, optimum):
    """From −5 dBm everywhere the common power-scaling direction is slow (MATH.md §6), but it gets there.

    The SCALE anchors trail the rising SINRs by ~1/ε = 20 iterations, so the surrogate under-states
    the capacity all the way up: measured 292 iterations to stay within 1 % (from p_max: 19)."""
    scenario, state, roles = setup
    trace = run_distributed(DIRECTIVE, scenario, state, roles, iterations=400,
                            initial_power_w=np.full(scenario.num_nodes, dbm_to_w(-5.0)))
    k = iterations_to(trace, optimum)
    print(f"s3 from -5 dBm: 1 % from iteration {k}")
    assert k <= 350
    assert gap_metric(trace.delivered_objective[-1], optimum, 2) < 0.005


def test_rates_follow_path_prices_and_messages_have_the_layout_size(setup):
    scenario, state, roles = setup
    solver = make_node_solver(DIRECTIVE, roles[0], scenario)
    assert isinstance(solver, LogRateSolver)
    assert solver.layout.size == 5 + 2 * 2 + scenario.channel.num_channels + 7 * 2
    trace = run_distributed(DIRECTIVE, scenario, state, roles, iterations=60)
    assert trace.rates_bps.shape == (60, 2) and trace.power_w.shape == (60, scenario.num_nodes)
    assert np.all(trace.rates_bps >= 1e3) and np.all(trace.rates_bps <= 2.5e5)


def test_s3_optimum_agrees_with_the_reference_solver_and_the_distributed_end_point(setup, optimum):
    reference = pytest.importorskip("decomposition.reference")
    scenario, state, roles = setup
    sol = reference.solve_centralized(DIRECTIVE, scenario, state)
    print(f"s3: SLSQP U* = {optimum:.5f}, reference SCALE U* = {sol.value:.5f}")
    assert sol.value == pytest.approx(optimum, abs=2e-3)
    trace = run_distributed(DIRECTIVE, scenario, state, roles, iterations=200)
    assert gap_metric(trace.delivered_objective[-1], sol.value, 2) < 0.005
