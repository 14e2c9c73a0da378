"""The fluid MAC: collision-driven backoff of the attempt rate, and the data plane honouring it."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env.network import advance_flow, backoff_cap


def test_backoff_halves_after_collisions_and_recovers_additively():
    cap = np.array([1.0, 0.4, 0.06, 0.5, 0.95])
    success = np.array([0.2, 0.49, 0.1, 0.9, 0.9])
    sent = np.array([True, True, True, True, False])
    assert backoff_cap(cap, success, sent).tolist() == pytest.approx([0.5, 0.2, 0.05, 0.6, 1.0])


def test_a_capped_radio_uses_no_more_airtime_than_its_cap():
    # one link 0 -> 1 at 100 bit/s, a backlog far larger than a period can carry
    next_hop = np.array([[1, -1]])
    rate = np.array([[0.0, 100.0], [0.0, 0.0]])
    queues = np.array([[1e6, 0.0]])
    out = advance_flow(queues, next_hop, rate, [0.0], [0], [1], np.array([True]), np.inf, 1.0,
                       airtime_cap=np.array([0.3, 1.0]))
    assert out.airtime[0] == pytest.approx(0.3)
    assert out.delivered_bits[0] == pytest.approx(30.0)  # 0.3 of the period at 100 bit/s
    free = advance_flow(queues, next_hop, rate, [0.0], [0], [1], np.array([True]), np.inf, 1.0)
    assert free.delivered_bits[0] == pytest.approx(100.0)
