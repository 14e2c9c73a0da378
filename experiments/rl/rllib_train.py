"""Distributed training with Ray RLlib: PPO with one shared policy through ``ParallelPettingZooEnv``.

The env is the same flat view as for SB3 (`experiments.rl.envs.EnvSpec.make_flat`), wrapped in
RLlib's ``ParallelPettingZooEnv`` and registered under ``ENV_NAME``. Every agent maps to the policy
``"shared"`` (parameter sharing, like SB3 + SuperSuit). ``num_env_runners=0`` samples in the
driver; more runners sample in Ray actors, on this machine or, with ``address``, on a cluster
(``ray start --head`` on one machine, ``ray start --address=<head>:6379`` on the others, then
``train_rllib(..., address="auto")`` on the head — see docs/rl.md).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from tqdm import tqdm

from controllers.rllib_policy import CHECKPOINT_DIR
from experiments.rl.envs import EnvSpec
from experiments.rl.rllib_export import export_module, flat_meta

ENV_NAME = "swarmcontrol_flat"
POLICY_ID = "shared"


def make_rllib_env(config: dict[str, Any]) -> Any:
    """RLlib env creator: ``config`` holds the `EnvSpec` fields (and an optional ``seed``)."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    fields = {k: v for k, v in dict(config).items() if k in EnvSpec.__dataclass_fields__}
    seed = config.get("seed")
    worker = getattr(config, "worker_index", 0)
    vector = getattr(config, "vector_index", 0)
    first = None if seed is None else int(seed) + 1000 * int(worker) + int(vector)
    return ParallelPettingZooEnv(EnvSpec(**fields).make_flat(seed=first))


def build_config(env_spec: EnvSpec, seed: int = 0, num_env_runners: int = 0, train_batch_size: int = 400,
                 minibatch_size: int = 100, num_epochs: int = 2) -> Any:
    """The ``PPOConfig`` (new API stack) for shared-parameter PPO on ``env_spec``."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    if num_env_runners < 0:
        raise ValueError(f"num_env_runners: got {num_env_runners!r}; allowed: an integer >= 0 (0 = the driver)")
    register_env(ENV_NAME, make_rllib_env)
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={**env_spec.to_dict(), "seed": int(seed)})
        .framework("torch")
        .env_runners(num_env_runners=num_env_runners, num_envs_per_env_runner=1,
                     rollout_fragment_length="auto")
        .multi_agent(policies={POLICY_ID}, policy_mapping_fn=lambda agent_id, *args, **kwargs: POLICY_ID)
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={POLICY_ID: RLModuleSpec()}))
        .training(train_batch_size_per_learner=train_batch_size, minibatch_size=minibatch_size,
                  num_epochs=num_epochs, lr=3e-4)
        .debugging(seed=int(seed))
    )


def _scalar(result: dict[str, Any], *keys: str) -> float | None:
    node: Any = result
    for key in keys:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    return float(node) if isinstance(node, int | float) else None


def _total(result: dict[str, Any], *keys: str) -> float | None:
    """A count RLlib reports either as a number or per agent (a dict): the sum over agents."""
    node: Any = result
    for key in keys:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    if isinstance(node, dict):
        values = [float(v) for v in node.values() if isinstance(v, int | float)]
        return sum(values) if values else None
    return float(node) if isinstance(node, int | float) else None


def train_rllib(env_spec: EnvSpec, iterations: int = 2, seed: int = 0, out: str | Path | None = None,
                num_env_runners: int = 0, address: str | None = None, num_cpus: int | None = 2,
                progress: bool = True, **config_options: Any) -> dict[str, Any]:
    """Run ``iterations`` RLlib PPO iterations on a local Ray instance (or the cluster at ``address``).

    Returns per iteration the env steps sampled and the mean episode return where RLlib reports one;
    with ``out`` also saves a checkpoint there (``out/rllib_checkpoint``, with the actor exported for
    the ``rl`` controller: `experiments.rl.rllib_export`) and writes ``rllib.json``.
    """
    import ray

    if not isinstance(iterations, int) or iterations < 1:
        raise ValueError(f"iterations: got {iterations!r}; allowed: an integer >= 1")
    started = not ray.is_initialized()
    if started:
        if address is None:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    algo = build_config(env_spec, seed=seed, num_env_runners=num_env_runners, **config_options).build_algo()
    rows = []
    try:
        for i in tqdm(range(iterations), desc="rllib", unit="iter", disable=not progress, leave=False):
            result = algo.train()
            rows.append({
                "iteration": i + 1,
                "env_steps_sampled": _scalar(result, "env_runners", "num_env_steps_sampled_lifetime"),
                "agent_steps_sampled": _total(result, "env_runners", "num_agent_steps_sampled_lifetime"),
                "episode_return_mean": _scalar(result, "env_runners", "episode_return_mean"),
            })
        summary: dict[str, Any] = {"iterations": rows, "env": env_spec.to_dict(), "seed": int(seed)}
        if out is not None:
            out = Path(out)
            out.mkdir(parents=True, exist_ok=True)
            checkpoint = algo.save_to_path(str((out / CHECKPOINT_DIR).resolve()))
            exported = export_module(algo.get_module(POLICY_ID), flat_meta(env_spec), checkpoint)
            summary["checkpoint"], summary["policy"] = str(checkpoint), str(exported)
            from experiments.rl.sb3_train import write_json

            write_json(out / "rllib.json", summary)
        return json.loads(json.dumps(summary))
    finally:
        algo.stop()
        if started:
            ray.shutdown()
