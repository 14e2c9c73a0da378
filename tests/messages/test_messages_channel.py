"""The neighbor message channel: range, delay, loss, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env.errors import ScenarioError
from swarm_env.messages import MessageChannel


def _line_reach(n: int) -> np.ndarray:
    """Nodes on a line hear only their immediate neighbours."""
    reach = np.zeros((n, n), dtype=bool)
    for i in range(n - 1):
        reach[i, i + 1] = reach[i + 1, i] = True
    return reach


def test_delivered_next_step_to_neighbours_in_range_only():
    ch = MessageChannel(num_nodes=3, size=2)
    ch.reset(np.random.default_rng(0))
    msgs = np.array([[1, 1], [2, 2], [3, 3]], dtype=np.float32)
    assert not ch.inbox().valid.any()
    ch.send(msgs, _line_reach(3))
    box = ch.advance()
    # receiver 0 hears 1 only; receiver 1 hears 0 and 2; receiver 2 hears 1
    assert box.valid.tolist() == [[False, True, False], [True, False, True], [False, True, False]]
    assert box.values[1, 0].tolist() == [1, 1] and box.values[1, 2].tolist() == [3, 3]
    assert box.values[0, 2].tolist() == [0, 0]
    assert box.age_steps[1, 0] == 1 and box.age_steps[0, 2] == -1


def test_delay_and_newest_message_wins():
    ch = MessageChannel(num_nodes=2, size=1, delay_steps=2)
    ch.reset(np.random.default_rng(0))
    reach = _line_reach(2)
    ch.send(np.array([[10.0], [20.0]]), reach)
    assert not ch.advance().valid.any()  # one step later: still in flight
    ch.send(np.array([[11.0], [21.0]]), reach)
    box = ch.advance()  # the first batch has now waited two steps
    assert box.values[1, 0, 0] == 10.0 and box.age_steps[1, 0] == 2
    box = ch.advance()
    assert box.values[1, 0, 0] == 11.0 and box.values[0, 1, 0] == 21.0


def test_loss_rate_matches_probability_and_is_seeded():
    n, steps, p = 10, 200, 0.2
    full = ~np.eye(n, dtype=bool)

    def run(seed):
        ch = MessageChannel(num_nodes=n, size=1, loss_prob=p)
        ch.reset(np.random.default_rng(seed))
        got = []
        for t in range(steps):
            ch.send(np.full((n, 1), t, dtype=np.float32), full)
            box = ch.advance()
            got.append((box.age_steps == 1).sum())
        return np.array(got)

    a, b, c = run(1), run(1), run(2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    delivered = a.sum() / (steps * n * (n - 1))
    # binomial: 18 000 trials, sd of the mean ~0.003
    assert abs(delivered - (1 - p)) < 0.015


def test_bad_parameters_name_the_field():
    with pytest.raises(ScenarioError, match="message_loss"):
        MessageChannel(3, 2, loss_prob=1.5)
    with pytest.raises(ScenarioError, match="message_delay_steps"):
        MessageChannel(3, 2, delay_steps=0)
