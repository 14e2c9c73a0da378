"""Checkpoints of a training run: ``<out>/checkpoints/model_<timesteps>.zip``, newest = most timesteps."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from controllers.rl_policy import FlatMeta, save_model

CHECKPOINT_DIR = "checkpoints"
_NAME = re.compile(r"^model_(\d+)\.zip$")


def checkpoint_path(out: str | Path, timesteps: int) -> Path:
    return Path(out) / CHECKPOINT_DIR / f"model_{int(timesteps)}.zip"


def save_checkpoint(model: Any, out: str | Path, meta: FlatMeta) -> Path:
    """Save ``model`` (and an off-policy algorithm's replay buffer) at its current timestep count."""
    path = save_model(model, checkpoint_path(out, model.num_timesteps), meta)
    if getattr(model, "replay_buffer", None) is not None:
        model.save_replay_buffer(str(path.with_suffix(".replay.pkl")))
    return path


def latest_checkpoint(out: str | Path) -> Path | None:
    """The checkpoint with the most timesteps under ``out`` (None if there is none)."""
    folder = Path(out) / CHECKPOINT_DIR
    if not folder.is_dir():
        return None
    found = [(int(m.group(1)), p) for p in folder.iterdir() if (m := _NAME.match(p.name))]
    return max(found)[1] if found else None
