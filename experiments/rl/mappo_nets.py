"""The critic and running statistics of the MAPPO/IPPO trainer (the actor: `controllers.mappo_actor`).

The critic reads the centralized input (MAPPO: the normalized global state beside the agent's own
observation) or the observation alone (IPPO). `RunningNorm` keeps a running mean/variance (parallel
update) for the critic's state and the reward scale.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from controllers.mappo_actor import mlp


class RunningNorm:
    """Running mean and variance of vectors (or scalars), for normalizing inputs and rewards."""

    def __init__(self, shape: tuple[int, ...] = (), clip: float = 10.0) -> None:
        self.mean = np.zeros(shape)
        self.var = np.ones(shape)
        self.count = 1e-4
        self.clip = clip

    def update(self, batch: np.ndarray) -> None:
        batch = np.asarray(batch, dtype=float)
        b_mean, b_var, b_count = batch.mean(axis=0), batch.var(axis=0), batch.shape[0]
        delta, total = b_mean - self.mean, self.count + b_count
        self.mean = self.mean + delta * b_count / total
        m2 = self.var * self.count + b_var * b_count + delta ** 2 * self.count * b_count / total
        self.var, self.count = m2 / total, total

    def normalize(self, x: np.ndarray) -> np.ndarray:
        return np.clip((x - self.mean) / np.sqrt(self.var + 1e-8), -self.clip, self.clip).astype(np.float32)

    def state_dict(self) -> dict:
        return {"mean": torch.as_tensor(self.mean), "var": torch.as_tensor(self.var), "count": float(self.count)}

    def load_state_dict(self, state: dict) -> None:
        self.mean, self.var = state["mean"].numpy().copy(), state["var"].numpy().copy()
        self.count = float(state["count"])


class Critic(nn.Module):
    """V(input): the centralized input (MAPPO) or the agent's observation (IPPO)."""

    def __init__(self, inp: int, hidden: int = 128, layers: int = 2) -> None:
        super().__init__()
        self.body = mlp(inp, hidden, layers)
        self.out = nn.Linear(hidden, 1)
        nn.init.orthogonal_(self.out.weight, gain=1.0)
        nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.body(x)).squeeze(-1)
