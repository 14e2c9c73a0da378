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

    def gather_rows(self, pairs: np.ndarray) -> np.ndarray:
        """(len(pairs), size): the messages of the flat (receiver · N + sender) pairs (leading axes of
        ``values`` flattened first, as `np.ravel` orders them)."""
        size = self.values.shape[-1]
        return np.take(self.values.reshape(-1, size), pairs, axis=0)


@dataclass(frozen=True)
class CompactInbox:
    """`Inbox` without its dense (N, N, size) array: each receiver's newest message from each sender is
    one of the few broadcasts still held, ``broadcasts[k]`` sent at step ``broadcast_steps[k]``.

    Why: every sender broadcasts one message a step, so a receiver's newest copy from sender i is
    sender i's broadcast of the step it was sent; storing the broadcasts instead of the N² copies keeps
    a 1 000-drone swarm with 1 633-float messages at a few MB instead of 6.5 GB. ``values`` builds the
    dense array on demand (tests, logging); `gather_rows` reads only the pairs asked for."""

    broadcast_steps: np.ndarray  # (H,) the steps of the broadcasts still held, ascending
    broadcasts: np.ndarray  # (H, N_senders, size) float32
    sent_step: np.ndarray  # (N_receivers, N_senders) the step of each held copy, -1 none
    valid: np.ndarray  # (N_receivers, N_senders) bool
    age_steps: np.ndarray  # (N_receivers, N_senders) int, -1 where invalid

    def gather_rows(self, pairs: np.ndarray) -> np.ndarray:
        pairs = np.asarray(pairs, dtype=np.int64).ravel()
        n_senders = self.valid.shape[1]
        senders = pairs % n_senders
        steps = np.where(self.valid.ravel()[pairs], self.sent_step.ravel()[pairs], -1)
        out = np.zeros((pairs.size, self.broadcasts.shape[-1]), dtype=np.float32)
        for h, step in enumerate(self.broadcast_steps):
            rows = np.flatnonzero(steps == step)
            if rows.size:
                out[rows] = self.broadcasts[h, senders[rows]]
        return out

    @property
    def values(self) -> np.ndarray:
        """(N_receivers, N_senders, size) float32, zeros where nothing valid is held."""
        n_r, n_s = self.valid.shape
        return self.gather_rows(np.arange(n_r * n_s)).reshape(n_r, n_s, -1)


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
        self._broadcasts: dict[int, np.ndarray] = {}  # sent step -> every sender's message, while a copy is held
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
            heard = delivered.T  # [receiver, sender]
            self._valid |= heard
            self._sent_step[heard] = sent_step
            self._broadcasts[sent_step] = messages
        held = set(np.unique(self._sent_step[self._valid]).tolist())
        for step in [s for s in self._broadcasts if s not in held]:
            del self._broadcasts[step]
        return self.inbox()

    def inbox(self) -> CompactInbox:
        valid, age = held_ages(self._valid, self._sent_step, self._step, self.max_age_steps)
        steps = np.array(sorted(self._broadcasts), dtype=np.int64)
        held = (np.stack([self._broadcasts[int(t)] for t in steps]) if steps.size
                else np.zeros((0, self.num_nodes, self.size), dtype=np.float32))
        return CompactInbox(broadcast_steps=steps, broadcasts=held, sent_step=self._sent_step.copy(), valid=valid,
                            age_steps=age)


def inbox_arrays(values: np.ndarray, valid: np.ndarray, sent_step: np.ndarray, step: int | np.ndarray,
                 max_age_steps: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(values, valid, age) a receiver holds, from the stored newest messages; messages older than
    ``max_age_steps`` are dropped. Leading axes (a batch of worlds, ``step`` per world) broadcast."""
    valid, age = held_ages(valid, sent_step, step, max_age_steps)
    if max_age_steps is None:
        # stored values are zero wherever nothing was ever received: a plain copy
        return values.copy(), valid, age
    return np.where(valid[..., None], values, np.float32(0.0)), valid, age


def held_ages(valid: np.ndarray, sent_step: np.ndarray, step: int | np.ndarray, max_age_steps: int | None
              ) -> tuple[np.ndarray, np.ndarray]:
    """(valid, age in steps, −1 where invalid) of the stored copies, those older than ``max_age_steps``
    dropped."""
    age = np.where(valid, step - sent_step, -1)
    valid = valid.copy()
    if max_age_steps is not None:
        valid &= age <= max_age_steps
        age = np.where(valid, age, -1)
    return valid, age
