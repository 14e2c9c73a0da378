"""A flat view of the environment for RL libraries: one Box observation and one Box action per agent.

Observation: the Dict observation flattened by `gymnasium.spaces.flatten` (Discrete and
MultiDiscrete parts one-hot), then scaled to [−1, 1] with the bounds of the union of all agents'
spaces, so every agent has the *same* space (needed for parameter sharing, e.g. SuperSuit).

Action: a vector in [−1, 1]^D decoded field by field:

* ``motion_mode``: 3 logits, argmax;
* ``velocity_mps``, ``position_m``, ``tx_power_dbm``: affine from [−1, 1] to the field's bounds;
* ``next_hop``: for each session N+1 logits (node index, then "none"), argmax;
* ``set_rate``: S values, > 0 means the controller sets the rate;
* ``source_rate_bps``: S values mapped log-uniformly onto [min_rate, max_rate];
* ``message``: M values sent as they are.

`FlatParallelEnv.encode_action` is the inverse map (used e.g. to clone an optimizer's actions).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from swarm_env.environment.parallel import SwarmParallelEnv
from swarm_env.wrappers.inner import InnerEnvPassThrough


class FlatParallelEnv(InnerEnvPassThrough, ParallelEnv):
    """Wraps a `SwarmParallelEnv` with flat, normalized, identical per-agent Box spaces."""

    def __init__(self, env: SwarmParallelEnv) -> None:
        self.env = env
        self.metadata = env.metadata
        self.possible_agents = list(env.possible_agents)
        self.render_mode = env.render_mode
        flat = {a: spaces.flatten_space(env.observation_space(a)) for a in self.possible_agents}
        low = np.min([s.low for s in flat.values()], axis=0).astype(np.float64)
        high = np.max([s.high for s in flat.values()], axis=0).astype(np.float64)
        self._obs_low, self._obs_span = low, np.maximum(high - low, 1e-12)
        dim = low.shape[0]
        self._obs_space = spaces.Box(-1.0, 1.0, (dim,), dtype=np.float32)
        lay = env.layout
        self._n, self._s, self._m = lay.num_nodes, lay.num_sessions, lay.message_size
        self._sizes = {"motion_mode": 3, "velocity_mps": 3, "position_m": 3, "tx_power_dbm": 1,
                       "next_hop": self._s * (self._n + 1), "set_rate": self._s,
                       "source_rate_bps": self._s, "message": self._m}
        self._act_space = spaces.Box(-1.0, 1.0, (sum(self._sizes.values()),), dtype=np.float32)

    @property
    def agents(self) -> list[str]:
        return self.env.agents

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Box:
        return self._act_space

    # --- observation ----------------------------------------------------------------------
    def flatten_observation(self, agent: str, observation: dict) -> np.ndarray:
        vec = spaces.flatten(self.env.observation_space(agent), observation).astype(np.float64)
        return np.clip(2.0 * (vec - self._obs_low) / self._obs_span - 1.0, -1.0, 1.0).astype(np.float32)

    # --- action ---------------------------------------------------------------------------
    def _split(self, vec: np.ndarray) -> dict[str, np.ndarray]:
        out, start = {}, 0
        for key, size in self._sizes.items():
            out[key] = vec[start:start + size]
            start += size
        return out

    def decode_action(self, agent: str, vec: Any) -> dict[str, Any]:
        vec = np.clip(np.asarray(vec, dtype=np.float64).reshape(self._act_space.shape), -1.0, 1.0)
        parts = self._split(vec)
        space = self.env.action_space(agent)

        def affine(key: str) -> np.ndarray:
            box = space[key]
            return (box.low + (parts[key] + 1.0) / 2.0 * (box.high - box.low)).astype(np.float32)

        rate_box = space["source_rate_bps"]
        frac = (parts["source_rate_bps"] + 1.0) / 2.0
        rate = rate_box.low * (rate_box.high / rate_box.low) ** frac
        return {
            "motion_mode": int(np.argmax(parts["motion_mode"])),
            "velocity_mps": affine("velocity_mps"),
            "position_m": affine("position_m"),
            "tx_power_dbm": affine("tx_power_dbm"),
            "next_hop": np.argmax(parts["next_hop"].reshape(self._s, self._n + 1), axis=1).astype(np.int64),
            "set_rate": (parts["set_rate"] > 0).astype(np.int8),
            "source_rate_bps": np.clip(rate, rate_box.low, rate_box.high).astype(np.float32),
            "message": parts["message"].astype(np.float32),
        }

    def encode_action(self, agent: str, action: dict[str, Any]) -> np.ndarray:
        """The flat vector that `decode_action` maps back to ``action`` (up to float rounding)."""
        space = self.env.action_space(agent)

        def unaffine(key: str) -> np.ndarray:
            box = space[key]
            span = np.maximum(box.high - box.low, 1e-12)
            return 2.0 * (np.asarray(action[key], dtype=np.float64) - box.low) / span - 1.0

        mode = -np.ones(3)
        mode[int(action["motion_mode"])] = 1.0
        hops = -np.ones((self._s, self._n + 1))
        hops[np.arange(self._s), np.asarray(action["next_hop"], dtype=int)] = 1.0
        rate_box = space["source_rate_bps"]
        rate = np.clip(np.asarray(action["source_rate_bps"], dtype=np.float64), rate_box.low, rate_box.high)
        frac = np.log(rate / rate_box.low) / np.maximum(np.log(rate_box.high / rate_box.low), 1e-12)
        vec = np.concatenate([
            mode, unaffine("velocity_mps"), unaffine("position_m"), unaffine("tx_power_dbm"), hops.ravel(),
            np.where(np.asarray(action["set_rate"]) > 0, 1.0, -1.0), 2.0 * frac - 1.0,
            np.clip(np.asarray(action["message"], dtype=np.float64), -1.0, 1.0),
        ])
        return np.clip(vec, -1.0, 1.0).astype(np.float32)

    # --- API ------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        obs, infos = self.env.reset(seed=seed, options=options)
        return {a: self.flatten_observation(a, o) for a, o in obs.items()}, infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        decoded = {a: self.decode_action(a, v) for a, v in actions.items()}
        obs, rewards, terms, truncs, infos = self.env.step(decoded)
        return {a: self.flatten_observation(a, o) for a, o in obs.items()}, rewards, terms, truncs, infos

