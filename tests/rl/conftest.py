"""RL tests share two cores with everything else: one torch thread keeps them fast and steady."""

from __future__ import annotations

try:
    import torch
except ImportError:  # the RL tests that need torch skip themselves
    torch = None

if torch is not None:
    torch.set_num_threads(1)
