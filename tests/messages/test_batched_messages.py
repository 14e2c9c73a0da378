"""The batched message channel equals one `MessageChannel` per world (the independent reference),
through loss, delay, ageing and the reset of single worlds."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env.batched.messages import BatchedMessageChannel
from swarm_env.errors import ActionError, SwarmEnvError
from swarm_env.messages import MessageChannel

B, N, M = 5, 7, 3


def _assert_inbox_equal(batched, k, single):
    got = batched.world(k)
    np.testing.assert_array_equal(got.values, single.values)
    np.testing.assert_array_equal(got.valid, single.valid)
    np.testing.assert_array_equal(got.age_steps, single.age_steps)


@pytest.mark.parametrize("loss,delay,max_age", [(0.0, 1, None), (0.3, 2, 4), (0.7, 3, None)])
def test_batched_channel_equals_one_channel_per_world_and_a_reset_world_starts_afresh(loss, delay, max_age):
    rng = np.random.default_rng(5)
    batched = BatchedMessageChannel(B, N, M, loss, delay, max_age)
    batched.reset([np.random.default_rng(40 + k) for k in range(B)])
    singles = [MessageChannel(N, M, loss, delay, max_age) for _ in range(B)]
    for k, single in enumerate(singles):
        single.reset(np.random.default_rng(40 + k))
    received = 0
    for step in range(14):
        if step == 6:  # world 2 restarts (auto-reset): in-flight copies dropped, fresh stream
            batched.reset([np.random.default_rng(99)], worlds=[2])
            singles[2] = MessageChannel(N, M, loss, delay, max_age)
            singles[2].reset(np.random.default_rng(99))
        messages = rng.normal(size=(B, N, M)).astype(np.float32)
        reach = rng.random((B, N, N)) < 0.6
        batched.send(messages, reach)
        inbox = batched.advance()
        for k, single in enumerate(singles):
            single.send(messages[k], reach[k])
            _assert_inbox_equal(inbox, k, single.advance())
        received += int(inbox.valid.sum())
    assert received > 0


def test_batched_channel_bad_input_names_the_field():
    with pytest.raises(SwarmEnvError, match="num_worlds"):
        BatchedMessageChannel(0, N, M)
    with pytest.raises(SwarmEnvError, match="message_loss"):
        BatchedMessageChannel(2, N, M, loss_prob=1.5)
    channel = BatchedMessageChannel(2, N, M)
    with pytest.raises(ActionError, match=r"messages\.shape"):
        channel.send(np.zeros((2, N, M + 1)), np.ones((2, N, N), bool))
    with pytest.raises(SwarmEnvError, match=r"rngs: got .1 generators"):
        channel.reset([np.random.default_rng(0)])
