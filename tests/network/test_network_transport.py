"""AIMD source rates and the controller override, worked period by period by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_env.errors import ActionError, SwarmEnvError
from swarm_env.network.flow import advance_flow
from swarm_env.network.transport import (
    AimdParams,
    aimd_update,
    controller_rate_mask,
    loss_signal,
    next_source_rates,
    resolve_source_rates,
)

PARAMS = AimdParams(increase_bps=10.0, decrease_factor=0.5, min_rate_bps=5.0, max_rate_bps=1000.0)


def test_aimd_sawtooth_by_hand():
    # 100 -> +10 -> 110 -> +10 -> 120 -> loss: x0.5 -> 60 -> +10 -> 70 -> loss -> 35
    losses = [False, False, True, False, True]
    rate = np.array([100.0])
    seen = []
    for lost in losses:
        rate = aimd_update(rate, [lost], PARAMS)
        seen.append(float(rate[0]))
    assert seen == [110.0, 120.0, 60.0, 70.0, 35.0]


def test_aimd_is_vectorized_and_clipped_per_session():
    params = AimdParams(
        increase_bps=(10.0, 1.0, 10.0), decrease_factor=0.5,
        min_rate_bps=(5.0, 5.0, 50.0), max_rate_bps=(1000.0, 1000.0, 60.0),
    )
    # s0: 995 + 10 -> capped at 1000; s1: 6 x 0.5 = 3 -> floored at 5; s2: 55 + 10 -> capped at 60
    out = aimd_update([995.0, 6.0, 55.0], [False, True, False], params)
    assert out.tolist() == [1000.0, 5.0, 60.0]


def test_loss_signal_from_drops_anywhere_or_a_full_source_queue():
    dropped = np.array([[0.0, 0.0, 3.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    source_queue = np.array([0.0, 500.0, 100.0])
    # s0 lost bits at node 2; s1's source queue 500 > 400; s2 neither
    assert loss_signal(dropped, source_queue, 400.0).tolist() == [True, True, False]
    assert loss_signal(dropped, source_queue).tolist() == [True, False, False]  # no threshold


def test_aimd_driven_by_the_data_plane_by_hand():
    # One hop at 100 bit/s, buffer 50 bits, one 1 s sub-step. AIMD a = 20, β = 0.5, start at 60.
    # p1: 60 in, 60 out                                     -> no loss -> 80
    # p2: 80 in, 80 out                                     -> no loss -> 100
    # p3: 100 in, 100 out                                   -> no loss -> 120
    # p4: 120 in, 100 out, 20 queued (<= 50)                -> no loss -> 140
    # p5: 20 + 140 = 160, 100 out, 60 > 50: 10 dropped      -> loss    -> 70
    # p6: 50 + 70 = 120, 100 out, 20 queued                 -> no loss -> 90
    params = AimdParams(increase_bps=20.0, decrease_factor=0.5, min_rate_bps=1.0, max_rate_bps=1e6)
    g = np.zeros((2, 2))
    g[0, 1] = 100.0
    q = np.zeros((1, 2))
    rate = np.array([60.0])
    rates, drops = [], []
    for _ in range(6):
        flow = advance_flow(q, [[1, -1]], g, rate, [0], [1], np.array([True]), 50.0, 1.0, n_substeps=1)
        drops.append(float(flow.dropped_bits.sum()))
        rate = next_source_rates(rate, flow, [0], params)
        rates.append(float(rate[0]))
        q = flow.queues_bits
    assert rates == [80.0, 100.0, 120.0, 140.0, 70.0, 90.0]
    assert drops == [0.0, 0.0, 0.0, 0.0, 10.0, 0.0]


def test_source_queue_threshold_counts_as_loss():
    # Route broken, so 100 bits pile up at the source each period. Threshold 150: loss from period 2.
    params = AimdParams(increase_bps=10.0, decrease_factor=0.5, min_rate_bps=1.0, max_rate_bps=1e6,
                        queue_threshold_bits=150.0)
    g = np.zeros((2, 2))
    q = np.zeros((1, 2))
    rate = np.array([100.0])
    rates = []
    for _ in range(3):
        flow = advance_flow(q, [[-1, -1]], g, rate, [0], [1], np.array([True]), math.inf, 1.0)
        rate = next_source_rates(rate, flow, [0], params)
        rates.append(float(rate[0]))
        q = flow.queues_bits
    # queues 100 (no loss -> 110), 210 (loss -> 55), 265 (loss -> 27.5)
    assert rates == [110.0, 55.0, 27.5]


def test_controller_rates_win_where_set_and_aimd_runs_elsewhere():
    controller = np.array([np.nan, 42.0, np.nan])
    assert controller_rate_mask(controller, 3).tolist() == [False, True, False]
    assert controller_rate_mask(None, 3).tolist() == [False, False, False]
    assert resolve_source_rates(controller, [1.0, 2.0, 3.0]).tolist() == [1.0, 42.0, 3.0]
    assert resolve_source_rates(None, [1.0, 2.0]).tolist() == [1.0, 2.0]

    # one period through the data plane: no losses, so AIMD adds 10 where the controller is silent
    g = np.zeros((2, 2))
    g[0, 1] = 1e6
    flow = advance_flow(np.zeros((3, 2)), [[1, -1]] * 3, g, [100.0, 200.0, 300.0], [0, 0, 0], [1, 1, 1],
                        np.ones(3, dtype=bool), math.inf, 1.0)
    nxt = next_source_rates([100.0, 200.0, 300.0], flow, [0, 0, 0], PARAMS, controller_rate_bps=controller)
    assert nxt.tolist() == [110.0, 42.0, 310.0]
    # handing session 1 back to AIMD continues from the rate it used (42): 42 + 10
    assert next_source_rates(nxt, flow, [0, 0, 0], PARAMS).tolist() == [120.0, 52.0, 320.0]


@pytest.mark.parametrize("value", [-1.0, math.inf])
def test_bad_controller_rates_are_action_errors(value):
    with pytest.raises(ActionError, match=r"source_rate_bps\[1\]"):
        resolve_source_rates([np.nan, value], [1.0, 2.0])


def test_controller_rates_of_the_wrong_shape_are_rejected():
    with pytest.raises(ActionError, match=r"source_rate_bps\.shape"):
        resolve_source_rates([1.0], [1.0, 2.0])


@pytest.mark.parametrize(
    ("params", "field"),
    [
        (AimdParams(decrease_factor=1.0), r"aimd\.decrease_factor"),
        (AimdParams(decrease_factor=0.0), r"aimd\.decrease_factor"),
        (AimdParams(increase_bps=-1.0), r"aimd\.increase_bps\[0\]"),
        (AimdParams(min_rate_bps=10.0, max_rate_bps=5.0), r"aimd\.min_rate_bps"),
        (AimdParams(max_rate_bps=(1.0, 2.0, 3.0)), r"aimd\.max_rate_bps\.shape"),
    ],
)
def test_bad_aimd_params_name_the_field(params, field):
    with pytest.raises(SwarmEnvError, match=field):
        params.validate(num_sessions=2)
