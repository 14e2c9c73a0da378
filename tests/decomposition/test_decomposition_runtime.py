"""The distributed harness: failures never leak NaN, a node sees only its inputs, messages reach neighbors only."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from decomposition.directive import Directive
from decomposition.roles import NodeRole
from decomposition.runtime import build_inputs, message_neighbors, run_distributed
from decomposition.solvers import NodeSolver, make_node_solver
from decomposition.solvers.base import NodeInputs, NodeSolution
from decomposition.state import LinkSet, NetworkState
from swarm_env.scenarios.paper import s3
from swarm_env.units import dbm_to_w

DIRECTIVE = Directive(objective="max_log_rate", layers=("physical", "transport"))


@pytest.fixture(scope="module")
def setup():
    scenario = s3()
    state = NetworkState.from_scenario(scenario, seed=0)
    src, _ = scenario.session_endpoints()
    roles = [NodeRole(node.id, i, node.role, True, False, tuple(int(s) for s in np.flatnonzero(src == i)))
             for i, node in enumerate(scenario.nodes)]
    return scenario, state, roles


def test_every_solver_satisfies_the_protocol(setup):
    scenario, _, roles = setup
    for role in roles:
        solver = make_node_solver(DIRECTIVE, role, scenario)
        assert isinstance(solver, NodeSolver)
    mp = make_node_solver(Directive(objective="min_power", constraints={"min_sinr_db": 0.0}), roles[0], scenario)
    assert isinstance(mp, NodeSolver) and mp.layout == solver.layout


class Faulty:
    """Wraps a node's solver and breaks its update at some iterations: an exception, then NaN."""

    def __init__(self, inner, raise_at: set[int], nan_at: set[int]) -> None:
        self.inner = inner
        self.layout = inner.layout
        original = inner._update

        def broken(inputs: NodeInputs):
            if inputs.step in raise_at:
                raise RuntimeError("solver error (injected)")
            solution, message = original(inputs)
            if inputs.step in nan_at:
                return dataclasses.replace(solution, power_w=float("nan")), message
            return solution, message

        inner._update = broken

    def step(self, inputs: NodeInputs) -> tuple[NodeSolution, np.ndarray]:
        return self.inner.step(inputs)


def test_an_injected_failure_keeps_the_last_feasible_values_and_never_leaks_nan(setup):
    scenario, state, roles = setup
    programs = [make_node_solver(DIRECTIVE, role, scenario) for role in roles]
    programs[0] = Faulty(programs[0], raise_at={10, 11}, nan_at={20})
    trace = run_distributed(DIRECTIVE, scenario, state, roles, iterations=40, solvers=programs)
    assert {(it, node) for it, node, _ in trace.failures} == {(10, 0), (11, 0), (20, 0)}
    assert all("RuntimeError" in msg for it, _, msg in trace.failures if it in (10, 11))
    assert any("non-finite" in msg for it, _, msg in trace.failures if it == 20)
    for arr in (trace.power_w, trace.rates_bps, trace.objective, trace.violation):
        assert np.all(np.isfinite(arr))
    assert trace.power_w[10, 0] == trace.power_w[9, 0] == trace.power_w[11, 0]
    assert trace.rates_bps[11, 0] == trace.rates_bps[9, 0]
    assert trace.power_w[20, 0] == trace.power_w[19, 0]
    healthy = run_distributed(DIRECTIVE, scenario, state, roles, iterations=40)
    assert abs(trace.delivered_objective[-1] - healthy.delivered_objective[-1]) < 0.05  # it recovers


def test_failure_on_the_first_iteration_reports_the_nodes_current_values(setup):
    scenario, state, roles = setup
    solver = make_node_solver(DIRECTIVE, roles[0], scenario)
    faulty = Faulty(solver, raise_at={0}, nan_at=set())
    links = LinkSet.from_state(state, scenario)
    p_lim = (dbm_to_w(scenario.power_limits_dbm()[0]), dbm_to_w(scenario.power_limits_dbm()[1]))
    hears = message_neighbors(state, p_lim[1])
    power = np.full(scenario.num_nodes, 5e-3)
    inputs = build_inputs(0, state, links, scenario, power, np.array([2e4, 2e4]), p_lim, hears, {}, 0)
    sol, msg = faulty.step(inputs)
    assert sol.failed and sol.power_w == 5e-3 and sol.rates_bps == {0: 2e4}
    assert msg.shape == (solver.layout.size,) and np.all(np.isfinite(msg))


def same_inputs(a: NodeInputs, b: NodeInputs) -> bool:
    for f in dataclasses.fields(NodeInputs):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "inbox":
            if x.keys() != y.keys() or not all(np.array_equal(x[k], y[k]) for k in x):
                return False
        elif isinstance(x, np.ndarray):
            if not np.array_equal(x, y):
                return False
        elif x != y:
            return False
    return True


def test_a_node_step_depends_only_on_its_inputs(setup):
    """Perturbing what node 0 cannot measure (a far pair's gain, others' limits) leaves its output unchanged."""
    scenario, state, roles = setup
    links = LinkSet.from_state(state, scenario)
    p_lim = (dbm_to_w(scenario.power_limits_dbm()[0]), dbm_to_w(scenario.power_limits_dbm()[1]))
    hears = message_neighbors(state, p_lim[1])
    power = np.full(scenario.num_nodes, 5e-3)
    rates = np.array([2e4, 1e4])
    inbox = {2: np.linspace(0.0, 1.0, make_node_solver(DIRECTIVE, roles[0], scenario).layout.size)}

    gain = state.gain.copy()
    gain[6, 7] *= 3.0  # D1 <-> D2: neither transmits, neither is node 0
    gain[7, 6] *= 3.0
    other = NetworkState(state.positions_m, gain, state.noise_w,
                         state.next_hop, state.session_active)
    other_limits = (p_lim[0].copy(), p_lim[1].copy())
    other_limits[1][5] *= 0.5  # another node's hardware limit
    a = build_inputs(0, state, links, scenario, power, rates, p_lim, hears, inbox, 3)
    b = build_inputs(0, other, LinkSet.from_state(other, scenario), scenario, power, rates, other_limits,
                     message_neighbors(other, other_limits[1]), inbox, 3)
    assert same_inputs(a, b)
    sa, ma = make_node_solver(DIRECTIVE, roles[0], scenario).step(a)
    sb, mb = make_node_solver(DIRECTIVE, roles[0], scenario).step(b)
    assert sa == sb and np.array_equal(ma, mb)
    # and it does react to what it measures: a different incoming-link SINR at R1 changes R1's prices
    c = build_inputs(2, state, links, scenario, power, rates, p_lim, hears, {}, 3)
    d = dataclasses.replace(c, in_links=tuple(dataclasses.replace(k, load_bps=2 * k.load_bps) for k in c.in_links))
    solver_c, solver_d = (make_node_solver(DIRECTIVE, roles[2], scenario) for _ in range(2))
    solver_c.step(c)
    solver_d.step(c)  # the first step only initializes λ = 1/(H·c)
    _, mc = solver_c.step(c)
    _, md = solver_d.step(d)
    assert not np.array_equal(mc, md)


class Recorder:
    """A node program that keeps the current values and records who it heard from."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.layout = inner.layout
        self.heard: list[set[int]] = []

    def step(self, inputs: NodeInputs) -> tuple[NodeSolution, np.ndarray]:
        self.heard.append(set(inputs.inbox))
        return self.inner.step(inputs)


def test_messages_reach_only_neighbors_in_range_and_arrive_one_step_late(setup):
    scenario, state, roles = setup
    programs = [Recorder(make_node_solver(DIRECTIVE, role, scenario)) for role in roles]
    trace = run_distributed(DIRECTIVE, scenario, state, roles, iterations=5, solvers=programs)
    hears = message_neighbors(state, dbm_to_w(scenario.power_limits_dbm()[1]))
    for i, prog in enumerate(programs):
        assert prog.heard[0] == set()  # nothing has been delivered yet at the first iteration
        assert prog.heard[1] == set(np.flatnonzero(hears[:, i]).tolist())
        assert i not in prog.heard[1]
    assert not np.all(hears)  # s3's far corners do not hear each other
    assert np.all(trace.iteration_time_s > 0) and np.all(trace.solver_time_s > 0)
    assert np.all(trace.iteration_time_s >= trace.solver_time_s)


def test_loss_drops_messages_with_the_seeded_probability(setup):
    scenario, state, roles = setup
    programs = [Recorder(make_node_solver(DIRECTIVE, role, scenario)) for role in roles]
    run_distributed(DIRECTIVE, scenario, state, roles, iterations=2, solvers=programs, message_loss=1.0)
    assert all(not h for prog in programs for h in prog.heard)


def test_dispatch_rejects_what_it_cannot_solve(setup):
    scenario, _, roles = setup
    with pytest.raises(ValueError, match="min_sinr_db"):
        make_node_solver(Directive(objective="min_power"), roles[0], scenario)
    with pytest.raises(TypeError):
        make_node_solver("max_log_rate", roles[0], scenario)

    class Program:
        directive = DIRECTIVE

    assert make_node_solver(Program(), roles[0], scenario).layout.size == make_node_solver(
        DIRECTIVE, roles[0], scenario).layout.size


def test_a_collapsed_link_keeps_messages_finite_in_float32(setup):
    """Sources at p_min for a long run: prices hit their ceiling, messages stay finite on the float32 channel."""
    scenario, state, roles = setup
    frozen = [NodeRole(r.node_id, r.index, r.role, False, False, r.optimizes_rate) for r in roles]
    trace = run_distributed(DIRECTIVE, scenario, state, frozen, iterations=120,
                            initial_power_w=np.full(scenario.num_nodes, dbm_to_w(-20.0)))
    assert not trace.failures
    assert np.all(np.isfinite(trace.rates_bps)) and np.all(np.isfinite(trace.delivered_objective))
