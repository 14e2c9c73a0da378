"""The batched RL view as a Stable-Baselines3 `VecEnv`: one sub-environment per (world, agent).

    from stable_baselines3 import PPO
    from swarm_env.batched.vec_env import BatchedVecEnv
    venv = BatchedVecEnv(swarm_env.batched_env("s3_fdm", num_worlds=64))
    PPO("MlpPolicy", venv).learn(100_000)

Parameter sharing, as SuperSuit's PettingZoo-to-VecEnv conversion does: sub-environment k·N + i is
agent i of world k, so SB3 sees B·N environments with one observation space (the RL view's
``observation`` vector) and one action space.

**Actions.** SB3's algorithms take one Box or one MultiDiscrete, not the view's Dict of continuous
and discrete parts, so the action is one Box(−1, 1) of size C + D: the first C entries are the
continuous action; each of the last D entries chooses among its n discrete options by n equal bins
of [−1, 1] (bin j = [−1 + 2j/n, −1 + 2(j+1)/n)). A next-hop choice outside the mask is kept as the
current hop (the view's ``mask_violation="clip"``). `action_masks()` gives the (B·N, S·(K+1) + …)
masks in the MultiDiscrete layout sb3-contrib's MaskablePPO reads.

**Episodes.** Every agent of a world is done when its world's episode ends (truncation at
``max_periods``); its info then holds ``terminal_observation`` and ``TimeLimit.truncated`` as SB3
expects, and the world has already started its next episode (`BatchedRLEnv`'s auto-reset).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
except ImportError as exc:  # pragma: no cover - the rl extra installs it
    raise ImportError("swarm_env.batched.vec_env needs stable-baselines3: install torch==2.13.0, then "
                      "`pip install -e .[rl]`") from exc

from swarm_env.batched.rl_env import BatchedRLEnv
from swarm_env.errors import ActionError, field_error


def discrete_from_bins(values: np.ndarray, nvec: np.ndarray) -> np.ndarray:
    """(..., D) choices from values in [−1, 1]: option j of n where the value lies in bin j of n."""
    u = (np.clip(np.asarray(values, dtype=float), -1.0, 1.0) + 1.0) / 2.0
    return np.minimum(np.floor(u * nvec).astype(np.int64), nvec - 1)


class BatchedVecEnv(VecEnv):
    """A `BatchedRLEnv` as an SB3 `VecEnv` (see the module docstring)."""

    def __init__(self, env: BatchedRLEnv) -> None:
        self.env = env
        self.num_worlds = env.num_worlds
        self.num_agents = len(env.possible_agents)
        lay = env.layout
        self._cont_size = lay.continuous_size
        self._nvec = np.array(lay.discrete_nvec, dtype=np.int64)
        obs_space = env.observation_space(env.possible_agents[0])["observation"]
        action_space = spaces.Box(-1.0, 1.0, (self._cont_size + self._nvec.size,), dtype=np.float32)
        self.render_mode = None
        super().__init__(self.num_worlds * self.num_agents, obs_space, action_space)
        self._actions: np.ndarray | None = None
        self._seed: int | None = None
        self._obs: dict[str, np.ndarray] | None = None

    # --- VecEnv ---------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        obs, _ = self.env.reset(seed=self._seed)
        self._seed = None
        self._obs = self._arrays(obs)
        return self._obs["observation"].reshape(self.num_envs, -1)

    def step_async(self, actions: np.ndarray) -> None:
        arr = np.asarray(actions, dtype=float)
        want = (self.num_envs, self._cont_size + self._nvec.size)
        if arr.shape != want:
            raise field_error("actions.shape", arr.shape, f"{want}: one Box action per (world, agent) sub-env",
                              ActionError)
        self._actions = arr.reshape(self.num_worlds, self.num_agents, -1)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._actions is None:
            raise RuntimeError("step_wait() called before step_async()")
        act, self._actions = self._actions, None
        cont = act[..., : self._cont_size]
        disc = discrete_from_bins(act[..., self._cont_size:], self._nvec)
        obs, rewards, terminated, truncated, infos = self.env.step_arrays(cont, disc)
        self._obs = obs
        done = (terminated | truncated).reshape(-1)
        flat_obs = obs["observation"].reshape(self.num_envs, -1)
        out_infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        final = infos["final_observation"]
        if final is not None:
            agents = self.env.possible_agents
            for row in np.flatnonzero(np.repeat(infos["episode_done"], self.num_agents)):
                world, agent = divmod(int(row), self.num_agents)
                out_infos[row]["terminal_observation"] = final[agents[agent]]["observation"][world].copy()
                out_infos[row]["TimeLimit.truncated"] = True
        for row in np.flatnonzero(terminated.reshape(-1)):
            out_infos[row]["terminal_observation"] = flat_obs[row].copy()
            out_infos[row]["TimeLimit.truncated"] = False
        return flat_obs, rewards.reshape(-1).astype(np.float32), done, out_infos

    def close(self) -> None:
        self.env.close()

    def seed(self, seed: int | None = None) -> list[int | None]:
        """The seed of the next reset (world k: ``seed + k``)."""
        self._seed = None if seed is None else int(seed)
        return [self._seed] * self.num_envs

    def action_masks(self) -> np.ndarray:
        """(B·N, Σ nvec) the latest next-hop masks, the sub-band entry all allowed (MaskablePPO's layout)."""
        if self._obs is None:
            raise RuntimeError("action_masks() called before reset()")
        mask = self._obs["action_mask"].reshape(self.num_envs, -1).astype(bool)
        extra = int(self._nvec[self.env.layout.session_slots:].sum())
        return np.concatenate([mask, np.ones((self.num_envs, extra), dtype=bool)], axis=1)

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        if method_name == "action_masks":
            return list(self.action_masks()[self._indices(indices)])
        return [getattr(self, method_name)(*method_args, **method_kwargs)] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def get_images(self) -> list[Any]:
        return []

    # --- pieces ---------------------------------------------------------------------------
    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def _arrays(self, obs: dict[str, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        agents = self.env.possible_agents
        return {key: np.stack([obs[a][key] for a in agents], axis=1) for key in ("observation", "action_mask")}
