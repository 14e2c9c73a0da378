"""100-node swarms: the node programs (batch engine) reach 1 % of the certified optimum in ≤ 500 iterations.

Slow (the certified bracket takes 1–4 min per instance on 2 cores): ``python -m pytest -m slow``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from decomposition.batch import run_batch
from decomposition.compile import compile_directive
from decomposition.directive import Directive
from decomposition.reference.convex_bound import bracket_log_rate
from decomposition.runtime import gap_metric, power_limits_w
from decomposition.state import LinkSet, NetworkState
from swarm_env import scenarios

DIRECTIVE = Directive(objective="max_log_rate", layers=("physical", "transport"))


@pytest.mark.slow
@pytest.mark.parametrize("layout_seed", [0, 1])
def test_hundred_node_swarm_within_one_percent_in_500_iterations(layout_seed):
    swarm = scenarios.swarm(100, seed=layout_seed)
    scenario = dataclasses.replace(swarm, sessions=tuple(dataclasses.replace(s, min_rate_bps=10.0)
                                                         for s in swarm.sessions))
    state = NetworkState.from_scenario(scenario, seed=0)
    links = LinkSet.from_state(state, scenario)
    p_lo, p_hi = power_limits_w(DIRECTIVE, scenario)
    bracket = bracket_log_rate(links, scenario, p_lo, p_hi, np.array([s.min_rate_bps for s in scenario.sessions]),
                               np.array([s.max_rate_bps for s in scenario.sessions]))
    assert bracket.lower <= bracket.upper and bracket.relative_width < 1e-3
    programs = compile_directive(DIRECTIVE, scenario, state=state).instantiate_all()
    roles = [programs[nid].role for nid in scenario.node_ids]
    trace = run_batch(DIRECTIVE, scenario, state, roles, iterations=500)
    sessions = int(state.session_active.sum())
    upper = np.array([gap_metric(u, bracket.upper, sessions) for u in trace.delivered_objective])
    bad = np.flatnonzero(upper > 0.01)
    stays = int(bad[-1]) + 2 if bad.size else 1
    print(f"swarm100 layout {layout_seed}: U* in [{bracket.lower:.4f}, {bracket.upper:.4f}], δ <= 1 % from "
          f"iteration {stays}, final δ <= {100 * upper[-1]:.3f} %")
    assert stays <= 500
    assert upper[-1] <= 0.01 and trace.violation[-1] < 0.01
