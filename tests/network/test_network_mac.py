"""The fluid MAC: collision-driven backoff of the attempt rate, and the data plane honouring it."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env.errors import SwarmEnvError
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


def test_a_backlogged_queue_on_a_dead_link_attempts_only_when_the_mac_says_so():
    # node 0 -> 2 carries nothing (rate below the 1e-3 bit/s cut-off); node 1 -> 2 is fine
    next_hop = np.array([[2, -1, -1], [-1, 2, -1]])
    rate = np.zeros((3, 3))
    rate[0, 2], rate[1, 2] = 1e-9, 1000.0
    queues = np.array([[500.0, 0.0, 0.0], [0.0, 200.0, 0.0]])
    args = (queues, next_hop, rate, [10.0, 0.0], [0, 1], [2, 2], np.array([True, True]), np.inf, 1.0)
    cap = np.array([0.05, 1.0, 1.0])
    silent = advance_flow(*args, airtime_cap=cap)
    assert silent.airtime.tolist() == pytest.approx([0.0, 0.2, 0.0])  # 200 bits at 1000 bit/s
    trying = advance_flow(*args, airtime_cap=cap, attempt_dead_links=True)
    # the dead link's radio is on the air for its whole cap and delivers nothing: its backlog only grows
    assert trying.airtime[0] == pytest.approx(0.05)
    assert trying.delivered_bits.tolist() == pytest.approx([0.0, 200.0])
    assert trying.queues_bits[0, 0] == pytest.approx(510.0)
    assert trying.airtime[1] == pytest.approx(0.2)  # the live radio is unaffected
    # with nothing queued the dead link stays silent
    idle = advance_flow(np.zeros((2, 3)), next_hop, rate, [0.0, 0.0], [0, 1], [2, 2], np.array([True, True]),
                        np.inf, 1.0, airtime_cap=cap, attempt_dead_links=True)
    assert idle.airtime.tolist() == [0.0, 0.0, 0.0]


def test_a_dead_link_attempts_with_the_airtime_its_radio_has_left():
    # node 0 forwards session 0 on a live link (needs 0.4 of the period) and session 1 on a dead one
    next_hop = np.array([[1, -1, -1], [2, -1, -1]])
    rate = np.zeros((3, 3))
    rate[0, 1] = 1000.0
    queues = np.array([[400.0, 0.0, 0.0], [300.0, 0.0, 0.0]])
    out = advance_flow(queues, next_hop, rate, [0.0, 0.0], [0, 0], [1, 2], np.array([True, True]), np.inf, 1.0,
                       airtime_cap=np.array([0.9, 1.0, 1.0]), attempt_dead_links=True)
    assert out.delivered_bits.tolist() == pytest.approx([400.0, 0.0])
    assert out.airtime_by_session[:, 0].tolist() == pytest.approx([0.4, 0.5])
    assert out.airtime[0] == pytest.approx(0.9)
    with pytest.raises(SwarmEnvError, match="attempt_dead_links"):
        advance_flow(queues, next_hop, rate, [0.0, 0.0], [0, 0], [1, 2], np.array([True, True]), np.inf, 1.0,
                     attempt_dead_links="yes")
