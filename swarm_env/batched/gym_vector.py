"""The batched RL view as a Gymnasium `VectorEnv`: one sub-environment per (world, agent).

    from swarm_env.batched.gym_vector import BatchedGymVectorEnv
    envs = BatchedGymVectorEnv(swarm_env.batched_env("s3_fdm", num_worlds=64))
    obs, infos = envs.reset(seed=0)          # obs["observation"]: (64·N, D), obs["action_mask"]: (64·N, S, K+1)
    obs, rewards, terminations, truncations, infos = envs.step(envs.action_space.sample())

Parameter sharing as in `swarm_env.batched.vec_env`: sub-environment k·N + i is agent i of world k.
The spaces are the RL view's own: the observation a Dict of ``observation`` and ``action_mask``, the
action a Dict of ``continuous`` and ``discrete``, batched by Gymnasium's rules.

**Autoreset.** Same-step (``metadata["autoreset_mode"] = AutoresetMode.SAME_STEP``): a world whose
episode ends starts the next one in the same step. Its agents' last observations are in
``infos["final_obs"]`` (the same Dict layout, rows of the other sub-environments zero), and
``infos["_final_obs"]`` marks the rows that hold one.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from swarm_env.batched.rl_env import BatchedRLEnv
from swarm_env.errors import ActionError, field_error


class BatchedGymVectorEnv(VectorEnv):
    """A `BatchedRLEnv` as a Gymnasium `VectorEnv` (see the module docstring)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}  # noqa: RUF012 (Gymnasium's class attribute)

    def __init__(self, env: BatchedRLEnv) -> None:
        self.env = env
        self.num_worlds = env.num_worlds
        self.num_agents = len(env.possible_agents)
        self.num_envs = self.num_worlds * self.num_agents
        first = env.possible_agents[0]
        self.single_observation_space: spaces.Dict = env.observation_space(first)
        self.single_action_space: spaces.Dict = env.action_space(first)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """World k starts with ``seed + k``."""
        self.env.reset(seed=seed, options=options)
        return self._flat(self.env.observation_arrays()), {}

    def step(self, actions: dict[str, Any]) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray, dict]:
        if not isinstance(actions, dict) or set(actions) != {"continuous", "discrete"}:
            got = sorted(actions) if isinstance(actions, dict) else type(actions).__name__
            raise field_error("actions", got, "a dict with 'continuous' (num_envs, C) and 'discrete' (num_envs, D)",
                              ActionError)
        blocks = []
        for key in ("continuous", "discrete"):
            arr = np.asarray(actions[key])
            if arr.ndim != 2 or arr.shape[0] != self.num_envs:
                raise field_error(f"actions.{key}.shape", arr.shape, f"({self.num_envs}, size): one row per "
                                  "(world, agent) sub-environment", ActionError)
            blocks.append(arr.reshape(self.num_worlds, self.num_agents, -1))
        obs, rewards, terminated, truncated, infos = self.env.step_arrays(*blocks)
        out_infos: dict[str, Any] = {}
        final = infos["final_observation"]
        if final is not None:
            rows = np.repeat(infos["episode_done"], self.num_agents)
            agents = self.env.possible_agents
            out_infos["final_obs"] = {
                key: np.where(rows.reshape(-1, *([1] * (np.ndim(obs[key]) - 2))),
                              np.stack([final[a][key] for a in agents], axis=1).reshape(self.num_envs,
                                                                                        *obs[key].shape[2:]),
                              0).astype(obs[key].dtype)
                for key in ("observation", "action_mask")}
            out_infos["_final_obs"] = rows
        return (self._flat(obs), rewards.reshape(-1), terminated.reshape(-1), truncated.reshape(-1), out_infos)

    def close_extras(self, **kwargs: Any) -> None:
        self.env.close()

    def _flat(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {key: obs[key].reshape(self.num_envs, *obs[key].shape[2:]) for key in ("observation", "action_mask")}
