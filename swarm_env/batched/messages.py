"""The lossy neighbour message channel of `swarm_env.messages.MessageChannel` for B worlds.

Every world broadcasts once per step, as in the single channel. Each world has its own loss
generator, drawn in the single channel's order, so world k equals a `MessageChannel` reset with
`rngs[k]`. Worlds can be reset one at a time (the batched world's auto-reset): a reset world's
messages still in flight are dropped, and its step count starts again at 0.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from swarm_env.batched.worlds import check_num_worlds
from swarm_env.errors import ActionError, SwarmEnvError, field_error
from swarm_env.messages import Inbox, MessageChannel, inbox_arrays


@dataclass(frozen=True)
class BatchedInbox:
    """`Inbox` with a leading world axis."""

    values: np.ndarray  # (B, N_receivers, N_senders, size) float32
    valid: np.ndarray  # (B, N_receivers, N_senders) bool
    age_steps: np.ndarray  # (B, N_receivers, N_senders) int, -1 where invalid

    def world(self, k: int) -> Inbox:
        return Inbox(values=self.values[k], valid=self.valid[k], age_steps=self.age_steps[k])

    def gather_rows(self, pairs: np.ndarray) -> np.ndarray:
        """(len(pairs), size) the messages of flat (world, receiver, sender) pairs (`Inbox.gather_rows`)."""
        return np.take(self.values.reshape(-1, self.values.shape[-1]), pairs, axis=0)


class BatchedMessageChannel:
    """B message channels stepped together; see the module docstring."""

    def __init__(self, num_worlds: int, num_nodes: int, size: int, loss_prob: float = 0.0, delay_steps: int = 1,
                 max_age_steps: int | None = None) -> None:
        MessageChannel(num_nodes, size, loss_prob, delay_steps, max_age_steps)  # the single channel's checks
        self.num_worlds = check_num_worlds(num_worlds)
        self.num_nodes = num_nodes
        self.size = size
        self.loss_prob = float(loss_prob)
        self.delay_steps = delay_steps
        self.max_age_steps = max_age_steps
        b, n = self.num_worlds, num_nodes
        self._rngs = [np.random.default_rng(0) for _ in range(b)]
        # entries: (advances so far when sent, per-world step when sent (B,), messages, delivered)
        self._in_flight: deque[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = deque()
        self._advances = 0
        self._values = np.zeros((b, n, n, size), dtype=np.float32)
        self._valid = np.zeros((b, n, n), dtype=bool)
        self._sent_step = np.full((b, n, n), -1, dtype=np.int64)
        self._step = np.zeros(b, dtype=np.int64)

    def reset(self, rngs: Sequence[np.random.Generator], worlds: np.ndarray | None = None) -> None:
        """Reset every world (``worlds`` None) or the listed ones, each with its generator from ``rngs``
        (one per world reset, in order)."""
        index = np.arange(self.num_worlds) if worlds is None else np.asarray(worlds, dtype=np.int64).reshape(-1)
        if len(rngs) != index.size:
            raise field_error("rngs", f"{len(rngs)} generators", f"one per world reset ({index.size})", SwarmEnvError)
        for k, rng in zip(index, rngs, strict=True):
            self._rngs[int(k)] = rng
        self._values[index] = 0.0
        self._valid[index] = False
        self._sent_step[index] = -1
        self._step[index] = 0
        for _, _, _, delivered in self._in_flight:
            delivered[index] = False

    def send(self, messages: np.ndarray, reachable: np.ndarray) -> None:
        """Queue this step's broadcasts: messages (B, N, size); ``reachable[b, i, k]``: receiver k of
        world b hears sender i."""
        b, n = self.num_worlds, self.num_nodes
        msgs = np.asarray(messages, dtype=np.float32)
        if msgs.size != b * n * self.size:
            raise field_error("messages.shape", msgs.shape, f"({b}, {n}, {self.size})", ActionError)
        msgs = msgs.reshape(b, n, self.size)
        delivered = np.asarray(reachable, dtype=bool)
        if delivered.shape != (b, n, n):
            raise field_error("reachable.shape", delivered.shape, f"({b}, {n}, {n})", SwarmEnvError)
        delivered = delivered.copy()
        nodes = np.arange(n)
        delivered[:, nodes, nodes] = False
        if self.loss_prob > 0.0:
            kept = np.stack([rng.random((n, n)) >= self.loss_prob for rng in self._rngs])
            delivered &= kept
        self._in_flight.append((self._advances, self._step.copy(), msgs.copy(), delivered))

    def advance(self) -> BatchedInbox:
        """End the step in every world: deliver what has waited ``delay_steps`` and return the inboxes."""
        self._advances += 1
        self._step += 1
        while self._in_flight and self._advances - self._in_flight[0][0] >= self.delay_steps:
            _, sent_step, messages, delivered = self._in_flight.popleft()
            heard = np.swapaxes(delivered, 1, 2)  # [world, receiver, sender]
            # a dense masked copy: every (receiver, sender) slot that heard this broadcast takes it
            np.copyto(self._values, messages[:, None, :, :], where=heard[..., None])
            self._valid |= heard
            np.copyto(self._sent_step, sent_step[:, None, None], where=heard)
        return self.inbox()

    def inbox(self) -> BatchedInbox:
        return BatchedInbox(*inbox_arrays(self._values, self._valid, self._sent_step,
                                          self._step[:, None, None], self.max_age_steps))
