"""SB3 callbacks of a training run: periodic evaluation against the baselines, and checkpoints."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from controllers.rl_policy import FlatMeta
from experiments.rl.checkpoints import save_checkpoint
from experiments.rl.envs import EnvSpec
from experiments.rl.evaluation import SchemeResult, evaluate


def _crossed(before: int, now: int, every: int) -> bool:
    return every > 0 and now // every > before // every


class EvalCallback(BaseCallback):
    """Every ``every`` timesteps: evaluate the current policy on ``seeds`` and log it beside the baselines.

    A fresh run is evaluated at timestep 0 too (after a behaviour-cloning warm start: the cloned
    policy alone). The baselines' results are fixed (computed once, same seeds); each evaluation logs
    ``eval/<scheme>_return`` and ``eval/<scheme>_throughput_kbps`` for the policy (``rl``) and every
    baseline to the SB3 logger (TensorBoard, CSV) and appends a JSON line to ``log_path``.
    """

    def __init__(self, env_spec: EnvSpec, meta: FlatMeta, seeds: Sequence[int], every: int,
                 baselines: Mapping[str, SchemeResult], log_path: str | Path) -> None:
        super().__init__()
        self.env_spec, self.meta, self.seeds, self.every = env_spec, meta, list(seeds), int(every)
        self.baselines, self.log_path = dict(baselines), Path(log_path)
        self._last = 0
        self.history: list[dict[str, Any]] = []

    def _on_training_start(self) -> None:
        self._last = self.model.num_timesteps
        if self._last == 0:
            self.evaluate_now()

    def _on_step(self) -> bool:
        now = self.model.num_timesteps
        if _crossed(self._last, now, self.every):
            self.evaluate_now()
        self._last = now
        return True

    def evaluate_now(self) -> SchemeResult:
        result = evaluate(self.env_spec, ["rl"], self.seeds, model=(self.model, self.meta))["rl"]
        row = {"timesteps": int(self.model.num_timesteps), "rl": result.to_dict()}
        for name, res in {**self.baselines, "rl": result}.items():
            self.logger.record(f"eval/{name}_return", res.mean_return)
            self.logger.record(f"eval/{name}_throughput_kbps", res.mean_throughput_bps / 1e3)
        self.logger.dump(self.model.num_timesteps)
        self.history.append(row)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with self.log_path.open("a") as f:
            f.write(json.dumps(row) + "\n")
        return result


class CheckpointCallback(BaseCallback):
    """Every ``every`` timesteps: save a checkpoint (model + meta, atomically) under ``out``."""

    def __init__(self, out: str | Path, meta: FlatMeta, every: int) -> None:
        super().__init__()
        self.out, self.meta, self.every = Path(out), meta, int(every)
        self._last = 0
        self.saved: list[Path] = []

    def _on_training_start(self) -> None:
        self._last = self.model.num_timesteps

    def _on_step(self) -> bool:
        now = self.model.num_timesteps
        if _crossed(self._last, now, self.every):
            self.saved.append(save_checkpoint(self.model, self.out, self.meta))
        self._last = now
        return True
