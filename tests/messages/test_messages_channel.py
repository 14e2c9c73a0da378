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


def test_the_compact_inbox_equals_a_dense_reference_and_holds_few_broadcasts():
    """The channel stores broadcasts, not N² copies: its inbox equals a plain dense simulation of the
    documented rule (newest copy per sender, seeded loss, delay 2, ageing out), and holds at most one
    broadcast per step still referenced."""
    n, m, loss, delay, max_age = 9, 4, 0.6, 2, 5
    ch = MessageChannel(n, m, loss_prob=loss, delay_steps=delay, max_age_steps=max_age)
    ch.reset(np.random.default_rng(3))
    draws = np.random.default_rng(3)  # the same stream the channel draws its losses from
    data = np.random.default_rng(8)
    values = np.zeros((n, n, m), dtype=np.float32)
    sent = np.full((n, n), -1)
    pending = []
    for step in range(30):
        msgs = data.normal(size=(n, m)).astype(np.float32)
        reach = data.random((n, n)) < 0.7
        ch.send(msgs, reach)
        kept = reach & ~np.eye(n, dtype=bool) & (draws.random((n, n)) >= loss)
        pending.append((step, msgs, kept))
        box = ch.advance()
        while pending and step + 1 - pending[0][0] >= delay:
            at, old, heard = pending.pop(0)
            for i, k in zip(*np.nonzero(heard), strict=True):
                values[k, i], sent[k, i] = old[i], at
        age = np.where(sent >= 0, step + 1 - sent, -1)
        valid = (sent >= 0) & (age <= max_age)
        np.testing.assert_array_equal(box.valid, valid)
        np.testing.assert_array_equal(box.age_steps, np.where(valid, age, -1))
        np.testing.assert_array_equal(box.values, np.where(valid[..., None], values, 0.0))
        assert len(box.broadcast_steps) <= len(set(sent[sent >= 0].tolist()))


def test_a_thousand_node_inbox_with_long_messages_stays_small():
    n, m = 1000, 1633
    ch = MessageChannel(n, m)
    ch.reset(np.random.default_rng(0))
    reach = np.zeros((n, n), dtype=bool)
    idx = np.arange(n)
    reach[idx, (idx + 1) % n] = reach[(idx + 1) % n, idx] = True
    for step in range(3):
        ch.send(np.full((n, m), step, dtype=np.float32), reach)
        box = ch.advance()
    assert box.broadcasts.nbytes <= n * m * 4  # one broadcast held, not N² copies (6.5 GB)
    rows = box.gather_rows(np.array([1 * n + 0, 1 * n + 2, 1 * n + 5]))
    assert rows[0, 0] == 2.0 and rows[1, 0] == 2.0 and not rows[2].any()
