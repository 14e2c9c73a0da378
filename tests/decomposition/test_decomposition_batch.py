"""The vectorized batch engine runs exactly the node programs `run_distributed` runs, message by message."""

from __future__ import annotations

import numpy as np
import pytest

from decomposition.batch import run_batch
from decomposition.compile import compile_directive
from decomposition.directive import Directive
from decomposition.runtime import gap_metric, run_distributed
from decomposition.state import NetworkState
from swarm_env import scenarios

DIRECTIVE = Directive(objective="max_log_rate", layers=("physical", "transport"))


def _setup(scenario):
    state = NetworkState.from_scenario(scenario, seed=0)
    programs = compile_directive(DIRECTIVE, scenario, state=state).instantiate_all()
    return state, [programs[nid].role for nid in scenario.node_ids]


@pytest.mark.parametrize(("name", "iterations", "loss", "control_db"),
                         [("s3", 60, 0.0, 0.0), ("s3", 60, 0.2, 0.0), ("swarm32", 30, 0.3, 0.0),
                          ("swarm32", 30, 0.0, -10.0)])
def test_batch_equals_the_per_node_programs(name, iterations, loss, control_db):
    scenario = scenarios.get("s3") if name == "s3" else scenarios.swarm(32)
    state, roles = _setup(scenario)
    per_node = run_distributed(DIRECTIVE, scenario, state, roles, iterations=iterations, message_loss=loss, seed=3,
                               control_range_db=control_db)
    batch = run_batch(DIRECTIVE, scenario, state, roles, iterations=iterations, message_loss=loss, seed=3,
                      control_range_db=control_db)
    # same powers and rates at every iteration (float summation order is the only difference)
    np.testing.assert_allclose(batch.power_w, per_node.power_w, rtol=1e-9)
    np.testing.assert_allclose(batch.rates_bps, per_node.rates_bps, rtol=1e-9)
    np.testing.assert_allclose(batch.delivered_objective, per_node.delivered_objective, rtol=1e-9)
    assert not batch.failures and not per_node.failures
    # and the run moved: powers and rates changed from their start
    assert np.ptp(batch.rates_bps[:, 0]) > 0 and np.ptp(batch.power_w) > 0


def test_batch_on_s3_reaches_the_slsqp_checked_optimum():
    """U* = 19.18444 on s3 (SCALE reference, independently confirmed by SLSQP in the log-rate tests)."""
    scenario = scenarios.get("s3")
    state, roles = _setup(scenario)
    trace = run_batch(DIRECTIVE, scenario, state, roles, iterations=100)
    assert gap_metric(trace.delivered_objective[-1], 19.18444, 2) < 0.005


def test_batch_rejects_what_it_does_not_run():
    scenario = scenarios.get("s3")
    state, roles = _setup(scenario)
    with pytest.raises(ValueError, match=r"directive: .*allowed for run_batch"):
        run_batch(Directive(objective="min_power", layers=("physical",), constraints={"min_sinr_db": 5.0}),
                  scenario, state, roles, iterations=3)
    with pytest.raises(ValueError, match=r"options: unknown \[.power_step.\]"):
        run_batch(DIRECTIVE, scenario, state, roles, iterations=3, power_step=0.1)
    with pytest.raises(ValueError, match="iterations"):
        run_batch(DIRECTIVE, scenario, state, roles, iterations=0)
    with pytest.raises(ValueError, match="roles"):
        run_batch(DIRECTIVE, scenario, state, roles[:3], iterations=3)
