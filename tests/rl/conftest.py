"""RL tests share two cores with everything else: one torch thread keeps them fast and steady."""

from __future__ import annotations

try:
    import torch
except ImportError:  # the RL tests that need torch skip themselves
    torch = None

if torch is not None:
    torch.set_num_threads(1)


def pytest_configure(config):
    # until the marker is registered in pyproject.toml; RLlib tests carry `slow` too, so default runs skip them
    config.addinivalue_line("markers", "rllib: Ray RLlib tests (need the ray extra); run with `pytest -m rllib`")
