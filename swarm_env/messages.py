"""The lossy neighbor message channel: the only way agents learn about each other.

Each step every agent may broadcast one fixed-size float vector. A receiver in radio range gets it
after ``delay_steps`` steps (at least 1: "delivered next step"), unless the copy is lost; each
(sender, receiver) copy is lost independently with ``loss_prob``. A receiver keeps the newest
message from each sender and knows how old it is.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from swarm_env.errors import ScenarioError, field_error


@dataclass(frozen=True)
class Inbox:
    """What every receiver holds: the newest message from each sender, with its age in steps."""

    values: np.ndarray  # (N_receivers, N_senders, size) float32; zeros where nothing was received
    valid: np.ndarray  # (N_receivers, N_senders) bool
    age_steps: np.ndarray  # (N_receivers, N_senders) int; steps since it was sent, -1 where invalid


class MessageChannel:
    """Broadcast messages to neighbors with seeded loss and a fixed delay."""

    def __init__(self, num_nodes: int, size: int, loss_prob: float = 0.0, delay_steps: int = 1,
                 max_age_steps: int | None = None) -> None:
        if not isinstance(num_nodes, int) or num_nodes < 1:
            raise field_error("num_nodes", num_nodes, "an integer >= 1")
        if not isinstance(size, int) or size < 0:
            raise field_error("message_size", size, "an integer >= 0")
        if not (isinstance(loss_prob, (int, float)) and 0.0 <= loss_prob <= 1.0):
            raise field_error("message_loss", loss_prob, "a probability in [0, 1]")
        if not isinstance(delay_steps, int) or isinstance(delay_steps, bool) or delay_steps < 1:
            raise field_error("message_delay_steps", delay_steps, "an integer >= 1")
        if max_age_steps is not None and (not isinstance(max_age_steps, int) or max_age_steps < delay_steps):
            raise ScenarioError(
                f"message_max_age_steps: got {max_age_steps!r}; allowed: null or an integer >= delay ({delay_steps})"
            )
        self.num_nodes = num_nodes
        self.size = size
        self.loss_prob = float(loss_prob)
        self.delay_steps = delay_steps
        self.max_age_steps = max_age_steps
        self._rng = np.random.default_rng(0)
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        n = self.num_nodes
        self._rng = rng
        self._in_flight: deque[tuple[int, np.ndarray, np.ndarray]] = deque()
        self._values = np.zeros((n, n, self.size), dtype=np.float32)
        self._valid = np.zeros((n, n), dtype=bool)
        self._sent_step = np.full((n, n), -1, dtype=np.int64)
        self._step = 0

    def send(self, messages: np.ndarray, reachable: np.ndarray) -> None:
        """Queue this step's broadcasts. ``reachable[i, k]``: receiver k hears sender i."""
        n = self.num_nodes
        messages = np.asarray(messages, dtype=np.float32).reshape(n, self.size)
        delivered = np.asarray(reachable, dtype=bool).copy()
        np.fill_diagonal(delivered, False)
        if self.loss_prob > 0.0:
            delivered &= self._rng.random((n, n)) >= self.loss_prob
        self._in_flight.append((self._step, messages.copy(), delivered))

    def advance(self) -> Inbox:
        """End the step: deliver what has waited ``delay_steps`` and return every inbox."""
        self._step += 1
        while self._in_flight and self._step - self._in_flight[0][0] >= self.delay_steps:
            sent_step, messages, delivered = self._in_flight.popleft()
            senders, receivers = np.nonzero(delivered)
            self._values[receivers, senders] = messages[senders]
            self._valid[receivers, senders] = True
            self._sent_step[receivers, senders] = sent_step
        return self.inbox()

    def inbox(self) -> Inbox:
        return Inbox(*inbox_arrays(self._values, self._valid, self._sent_step, self._step, self.max_age_steps))


def inbox_arrays(values: np.ndarray, valid: np.ndarray, sent_step: np.ndarray, step: int | np.ndarray,
                 max_age_steps: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(values, valid, age) a receiver holds, from the stored newest messages; messages older than
    ``max_age_steps`` are dropped. Leading axes (a batch of worlds, ``step`` per world) broadcast."""
    age = np.where(valid, step - sent_step, -1)
    valid = valid.copy()
    if max_age_steps is None:
        # stored values are zero wherever nothing was ever received: a plain copy
        return values.copy(), valid, age
    valid &= age <= max_age_steps
    age = np.where(valid, age, -1)
    return np.where(valid[..., None], values, np.float32(0.0)), valid, age
