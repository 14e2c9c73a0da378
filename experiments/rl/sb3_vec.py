"""SuperSuit's SB3 vector-env wrapper with a working ``seed`` (see `experiments.rl.envs`)."""

from __future__ import annotations

from typing import Any

import numpy as np
from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper


class SeededVecEnv(SB3VecEnvWrapper):
    """Keeps the seed SB3 passes to ``seed`` and hands it to SuperSuit's next ``reset``; reports ``render_mode``.

    SuperSuit 3.11's wrapper inherits ``VecEnvWrapper.seed``, which calls ``ConcatVecEnv.seed``, a
    method SuperSuit no longer has; SB3 calls it whenever an algorithm gets a seed.
    """

    def __init__(self, venv: Any) -> None:
        super().__init__(venv.venv if isinstance(venv, SB3VecEnvWrapper) else venv)
        self._pending_seed: int | None = None

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        # SuperSuit's wrapper asks the inner ConcatVecEnv, which has no render_mode (SB3's VecMonitor warns)
        if attr_name == "render_mode":
            return [self.render_mode] * self.num_envs
        return super().get_attr(attr_name, indices)

    def seed(self, seed: int | None = None) -> list[int | None]:
        self._pending_seed = None if seed is None else int(seed)
        return [self._pending_seed] * self.num_envs

    def reset(self, seed: int | None = None, options: dict | None = None) -> np.ndarray:
        if seed is not None:
            self._pending_seed = int(seed)
        pending, self._pending_seed = self._pending_seed, None
        observations, self.reset_infos = self.venv.reset(seed=pending, options=options)
        return observations
