"""What a view over the Dict env passes through unchanged: rendering, closing, the global state and
the true snapshot (one copy for every wrapper of `swarm_env.wrappers`)."""

from __future__ import annotations

from typing import Any

import numpy as np


class InnerEnvPassThrough:
    """Mixin for a wrapper that keeps the Dict env in ``self.env``."""

    env: Any

    def render(self) -> np.ndarray | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()

    def state(self) -> np.ndarray:
        return self.env.state()

    def snapshot(self):
        """The Dict env's true state (for logging and tests; policies must never see it)."""
        return self.env.snapshot()
