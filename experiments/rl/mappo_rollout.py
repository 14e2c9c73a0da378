"""Rollouts for the MAPPO/IPPO trainer: whole seeded episodes of ``swarm_env.rl_env`` copies, and GAE.

One rollout plays one full episode in each of ``num_envs`` RL-view copies (or, `collect_batched`, in
each world of one batched env), every agent acting from
the shared actor on its local observation (`controllers.rl_local.localize`) under the view's mask
(the view's loop-free mask, which the local mask always contains). The episode ends by truncation
at ``max_periods``, so the last step bootstraps from the value of the final observation; nothing
terminates inside a rollout. Arrays are laid out (T, E, A, ...): step, env copy, agent.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from controllers.mappo_actor import env_continuous
from controllers.rl_local import local_mask, localize


@dataclass
class Rollout:
    """One rollout's samples (T steps, E env copies, A agents); ``obs``/``state`` have T + 1 steps."""

    obs: np.ndarray  # (T+1, E, A, D) local observations
    mask: np.ndarray  # (T+1, E, A, S, K+1)
    state: np.ndarray  # (T+1, E, G) the global state (env.state())
    cont: np.ndarray  # (T, E, A, C) raw Gaussian samples
    disc: np.ndarray  # (T, E, A, S[+1])
    logp: np.ndarray  # (T, E, A)
    reward: np.ndarray  # (T, E, A)

    @property
    def episode_returns(self) -> np.ndarray:
        """Each copy's episode return: the sum over steps and agents of the rewards (E,)."""
        return self.reward.sum(axis=(0, 2))


def _observe(obs: dict, agents: list[str], layout: Any) -> tuple[np.ndarray, np.ndarray]:
    vec = localize(np.stack([obs[a]["observation"] for a in agents]), layout)
    mask = np.stack([obs[a]["action_mask"] for a in agents]) & local_mask(vec, layout)
    return vec, mask


def collect(envs: list[Any], seeds: list[int], actor: Any, deadzone: float, generator: torch.Generator,
            device: str) -> Rollout:
    """Play one seeded episode in every env copy with the actor sampling actions (module docstring)."""
    layout = envs[0].layout
    agents = list(envs[0].possible_agents)
    obs_t, mask_t, state_t, cont_t, disc_t, logp_t, rew_t = [], [], [], [], [], [], []
    current = [env.reset(seed=int(s))[0] for env, s in zip(envs, seeds, strict=True)]
    while True:
        pairs = [_observe(o, agents, layout) for o in current]
        obs_t.append(np.stack([p[0] for p in pairs]))
        mask_t.append(np.stack([p[1] for p in pairs]))
        state_t.append(np.stack([env.state() for env in envs]))
        if not envs[0].agents:
            break
        E, A = len(envs), len(agents)
        flat_obs = torch.as_tensor(obs_t[-1].reshape(E * A, -1), device=device)
        flat_mask = torch.as_tensor(mask_t[-1].reshape(E * A, *mask_t[-1].shape[2:]), device=device)
        cont, disc, logp = actor.act(flat_obs, flat_mask, generator=generator)
        cont, disc, logp = cont.cpu().numpy(), disc.cpu().numpy(), logp.cpu().numpy()
        env_cont = env_continuous(cont, layout, deadzone)
        rewards = np.zeros((E, A))
        nxt = []
        for e, env in enumerate(envs):
            actions = {a: {"continuous": env_cont[e * A + k], "discrete": disc[e * A + k]}
                       for k, a in enumerate(agents)}
            o, r, _, _, _ = env.step(actions)
            if o and set(o) != set(agents):
                raise ValueError(f"agents: got {sorted(o)}; allowed: all of {agents} every step (no failures)")
            rewards[e] = [r[a] for a in agents]
            nxt.append(o)
        cont_t.append(cont.reshape(E, A, -1))
        disc_t.append(disc.reshape(E, A, -1))
        logp_t.append(logp.reshape(E, A))
        rew_t.append(rewards)
        current = [o if o else prev for o, prev in zip(nxt, current, strict=True)]
    return Rollout(np.stack(obs_t), np.stack(mask_t), np.stack(state_t), np.stack(cont_t), np.stack(disc_t),
                   np.stack(logp_t), np.stack(rew_t))


def collect_batched(env: Any, seeds: list[int], actor: Any, deadzone: float, generator: torch.Generator,
                    device: str) -> Rollout:
    """`collect` on one batched env (`swarm_env.batched_env`, a world per env copy): the same samples
    in the same (copy, agent) order, so the same actor and generator give the same rollout."""
    layout = env.layout
    b, a_count = env.num_worlds, len(env.possible_agents)
    env.reset(seed=[int(s) for s in seeds])
    current = env.observation_arrays()
    state = env.state()
    obs_t, mask_t, state_t, cont_t, disc_t, logp_t, rew_t = [], [], [], [], [], [], []
    for step in range(env.max_periods + 1):
        vec = localize(current["observation"], layout)
        obs_t.append(vec)
        mask_t.append(current["action_mask"] & local_mask(vec, layout))
        state_t.append(state)
        if step == env.max_periods:
            break
        flat_obs = torch.as_tensor(vec.reshape(b * a_count, -1), device=device)
        flat_mask = torch.as_tensor(mask_t[-1].reshape(b * a_count, *mask_t[-1].shape[2:]), device=device)
        cont, disc, logp = actor.act(flat_obs, flat_mask, generator=generator)
        cont, disc, logp = cont.cpu().numpy(), disc.cpu().numpy(), logp.cpu().numpy()
        env_cont = env_continuous(cont, layout, deadzone)
        _, rewards, _, _, infos = env.step_arrays(env_cont.reshape(b, a_count, -1), disc.reshape(b, a_count, -1))
        if not infos["alive"].all():
            raise ValueError("agents: a node failed; allowed: all agents every step (no failures)")
        cont_t.append(cont.reshape(b, a_count, -1))
        disc_t.append(disc.reshape(b, a_count, -1))
        logp_t.append(logp.reshape(b, a_count))
        rew_t.append(rewards)
        if step + 1 == env.max_periods:  # every world ended its episode and has already started the next
            current = {key: np.stack([infos["final_observation"][a][key] for a in env.possible_agents], axis=1)
                       for key in ("observation", "action_mask")}
            state = infos["final_state"]
        else:
            current = env.observation_arrays()
            state = env.state()
    return Rollout(np.stack(obs_t), np.stack(mask_t), np.stack(state_t), np.stack(cont_t), np.stack(disc_t),
                   np.stack(logp_t), np.stack(rew_t))


def gae(rewards: np.ndarray, values: np.ndarray, gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """(advantages, returns) of GAE(λ) for rewards (T, ...) and values (T+1, ...); the last value
    bootstraps the truncated episode."""
    adv = np.zeros_like(rewards)
    last = np.zeros(rewards.shape[1:])
    for t in range(rewards.shape[0] - 1, -1, -1):
        delta = rewards[t] + gamma * values[t + 1] - values[t]
        last = delta + gamma * lam * last
        adv[t] = last
    return adv, adv + values[:-1]
