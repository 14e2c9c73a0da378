"""The control broadcasts of the distributed harnesses: `MessageChannel`'s delivery, stored sparsely.

`swarm_env.messages.MessageChannel` keeps an N×N×size float32 inbox (4.5 GB at 1 000 nodes). The
harnesses need the same semantics — a broadcast reaches the neighbors in range one iteration late,
each dropped with the seeded probability (the same ``rng.random((N, N))`` draw per send, in the
same order), the newest message per sender kept, values float32 on the air — but only ever read a
node's few neighbors. So this keeps each iteration's payload once and, per (receiver, sender), the
iteration of the newest message delivered.
"""

from __future__ import annotations

import numpy as np


class Broadcasts:
    """Seeded, lossy, one-iteration-late neighbor broadcasts with the newest message kept per sender."""

    def __init__(self, num_nodes: int, loss_prob: float, rng: np.random.Generator) -> None:
        if not 0.0 <= float(loss_prob) <= 1.0:
            raise ValueError(f"message_loss: got {loss_prob!r}; allowed: a probability in [0, 1]")
        self.loss = float(loss_prob)
        self.rng = rng
        self.newest = np.full((num_nodes, num_nodes), -1, dtype=np.int64)  # [receiver, sender] -> iteration
        self.payloads: dict[int, object] = {}

    def send(self, step: int, payload: object, reachable: np.ndarray) -> None:
        """Broadcast iteration ``step``'s ``payload``; ``reachable[i, k]``: receiver k hears sender i."""
        delivered = np.asarray(reachable, dtype=bool).copy()
        np.fill_diagonal(delivered, False)
        if self.loss > 0.0:
            delivered &= self.rng.random(delivered.shape) >= self.loss
        senders, receivers = np.nonzero(delivered)
        self.newest[receivers, senders] = step
        self.payloads[step] = payload
        held = self.newest[self.newest >= 0]
        oldest = int(held.min()) if held.size else step
        for old in [s for s in self.payloads if s < oldest]:  # nobody holds these any more
            del self.payloads[old]

    def senders_heard_by(self, receiver: int) -> np.ndarray:
        return np.flatnonzero(self.newest[receiver] >= 0)
