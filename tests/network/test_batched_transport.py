"""Batched AIMD equals `next_source_rates` per world (the independent reference)."""

from __future__ import annotations

import numpy as np
import pytest
from test_batched_flow import _random_worlds

from swarm_env.batched.flow import advance_flow_batched
from swarm_env.batched.transport import next_source_rates_batched
from swarm_env.errors import ActionError
from swarm_env.network.transport import AimdParams, next_source_rates


@pytest.mark.parametrize("threshold", [np.inf, 2e4])
def test_batched_aimd_equals_next_source_rates_per_world(threshold):
    rng = np.random.default_rng(8)
    b, s, n = 32, 3, 8
    queues, table, rate, offered, src, dst, active, buffer, cap = _random_worlds(rng, b, s, n)
    params = AimdParams(increase_bps=4_000.0, decrease_factor=(0.5, 0.7, 0.6), min_rate_bps=1_000.0,
                        max_rate_bps=2e5, queue_threshold_bits=threshold)
    flow = advance_flow_batched(queues, table, rate, offered, src, dst, active, buffer, 1.0, airtime_cap=cap)
    controller = np.where(rng.random((b, s)) < 0.3, rng.uniform(0, 1e5, (b, s)), np.nan)
    got = next_source_rates_batched(offered, flow, src, params, controller)
    for k in range(b):
        ref = next_source_rates(offered[k], flow.world(k), src, params, controller[k])
        np.testing.assert_array_equal(got[k], ref)
    lost = (flow.dropped_bits.sum(axis=-1) > 0)
    assert lost.any() and (~lost).any()  # both branches of AIMD ran


def test_batched_aimd_bad_controller_rate_names_the_entry():
    rng = np.random.default_rng(0)
    queues, table, rate, offered, src, dst, active, buffer, _ = _random_worlds(rng, 4, 2, 6)
    flow = advance_flow_batched(queues, table, rate, offered, src, dst, active, buffer, 1.0)
    bad = np.full((4, 2), np.nan)
    bad[3, 1] = -5.0
    with pytest.raises(ActionError, match=r"source_rate_bps\[3, 1\]: got -5.0"):
        next_source_rates_batched(offered, flow, src, AimdParams(), bad)
