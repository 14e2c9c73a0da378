"""Behaviour cloning from SwarmControl: learn the optimizer's actions, as a warm start for RL.

`collect` runs SwarmControl (or any registered scheme) in the Dict env and records, per agent and
step, the flat observation the learner would see and the teacher's action encoded into the flat
action box with ``FlatParallelEnv.encode_action``. `fit` regresses the SB3 policy's deterministic
action (the Gaussian mean for PPO/A2C, the actor for SAC/TD3/DDPG) onto those targets by mean
squared error, so the argmax fields (mode, next hops) and the setpoints all move toward the teacher.
For actor-critic policies it also fits the value head to the teacher's discounted returns: a critic
left random would give PPO meaningless advantages and drag the cloned policy away in its first updates.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from controllers.base import spec_for
from experiments.rl.envs import EnvSpec
from experiments.rl.evaluation import policies_for
from swarm_env.wrappers import FlatParallelEnv


@dataclass(frozen=True)
class Demonstrations:
    """Teacher data: (flat observation, encoded teacher action) rows."""

    observations: np.ndarray  # (n, obs_dim) float32 in [-1, 1]
    actions: np.ndarray  # (n, act_dim) float32 in [-1, 1]
    returns: np.ndarray  # (n,) the agent's discounted return from that step to the episode's end
    teacher: str
    seeds: tuple[int, ...]
    gamma: float

    def __len__(self) -> int:
        return int(self.observations.shape[0])


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """G_t = r_t + γ·G_{t+1} along axis 0 of a (T, ...) reward array (G after the last step is 0)."""
    out = np.zeros_like(rewards, dtype=np.float64)
    running = np.zeros(rewards.shape[1:], dtype=np.float64)
    for t in range(rewards.shape[0] - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def collect(env_spec: EnvSpec, seeds: Sequence[int], teacher: str = "swarmcontrol", gamma: float = 0.99,
            progress: bool = False) -> Demonstrations:
    """Record ``teacher``'s episodes on ``seeds`` as flat (observation, action, return) rows."""
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma: got {gamma!r}; allowed: a discount in [0, 1]")
    obs_rows, act_rows, ret_rows = [], [], []
    for seed in tqdm(list(seeds), desc=f"bc: {teacher} episodes", unit="ep", disable=not progress, leave=False):
        env = env_spec.make()
        flat = FlatParallelEnv(env)
        try:
            policies = policies_for(teacher, env, int(seed))
            observations, _ = env.reset(seed=int(seed))
            for agent in env.possible_agents:
                policies[agent].reset(agent, spec_for(env, agent))
            agents = list(env.possible_agents)
            rewards = []
            while env.agents:
                if set(env.agents) != set(agents):
                    raise ValueError(f"teacher episode (seed {seed}): agents left mid-episode; allowed: episodes "
                                     "without node failures")
                actions = {a: policies[a].act(observations[a]) for a in agents}
                for a in agents:
                    obs_rows.append(flat.flatten_observation(a, observations[a]))
                    act_rows.append(flat.encode_action(a, actions[a]))
                observations, step_rewards, *_ = env.step(actions)
                rewards.append([step_rewards[a] for a in agents])
            ret_rows.append(discounted_returns(np.asarray(rewards, dtype=np.float64), gamma).ravel())
        finally:
            env.close()
    if not obs_rows:
        raise ValueError(f"seeds: got {list(seeds)}; allowed: at least one seed (no demonstrations collected)")
    return Demonstrations(np.stack(obs_rows), np.stack(act_rows), np.concatenate(ret_rows).astype(np.float32),
                          teacher, tuple(int(s) for s in seeds), float(gamma))


@dataclass(frozen=True)
class FitReport:
    """How well the policy reproduces the teacher after fitting."""

    epochs: int
    first_loss: float  # action MSE, first epoch
    final_loss: float  # action MSE, last epoch
    samples: int
    value_first_loss: float | None = None  # value MSE (actor-critic policies)
    value_final_loss: float | None = None


def deterministic_action(policy: Any, obs: Any) -> Any:
    """The policy's deterministic action as a differentiable tensor (SB3's ``_predict`` without no_grad)."""
    return policy._predict(obs, deterministic=True)


def fit(model: Any, demos: Demonstrations, epochs: int = 100, batch_size: int = 256, learning_rate: float = 1e-3,
        seed: int = 0, log_std: float | None = -1.0, fit_value: bool = True, progress: bool = False) -> FitReport:
    """Fit ``model.policy`` to ``demos`` by MSE (and its value head to the returns, with ``fit_value``);
    then set a Gaussian policy's log std to ``log_std``.

    Lowering the log std (exploration noise) after cloning keeps the first RL rollouts close to the
    cloned behaviour; ``None`` leaves it as it is.
    """
    import torch

    if epochs < 1:
        raise ValueError(f"epochs: got {epochs!r}; allowed: an integer >= 1")
    policy = model.policy
    device = policy.device
    gen = torch.Generator().manual_seed(int(seed))
    x = torch.as_tensor(demos.observations, dtype=torch.float32)
    y = torch.as_tensor(demos.actions, dtype=torch.float32)
    g = torch.as_tensor(demos.returns, dtype=torch.float32).reshape(-1, 1)
    with_value = fit_value and hasattr(policy, "predict_values")
    params = [p for name, p in policy.named_parameters() if "log_std" not in name and p.requires_grad]
    optim = torch.optim.Adam(params, lr=learning_rate)
    policy.set_training_mode(True)
    losses, value_losses = [], []
    for _ in tqdm(range(epochs), desc="bc: fit", unit="epoch", disable=not progress, leave=False):
        order = torch.randperm(len(x), generator=gen)
        total, total_value = 0.0, 0.0
        for start in range(0, len(x), batch_size):
            idx = order[start:start + batch_size]
            obs = x[idx].to(device)
            loss = torch.nn.functional.mse_loss(deterministic_action(policy, obs), y[idx].to(device))
            total += loss.item() * len(idx)
            if with_value:  # separate actor and critic networks in SB3's MlpPolicy: the terms do not compete
                value_loss = torch.nn.functional.mse_loss(policy.predict_values(obs), g[idx].to(device))
                total_value += value_loss.item() * len(idx)
                loss = loss + value_loss
            optim.zero_grad()
            loss.backward()
            optim.step()
        losses.append(total / len(x))
        value_losses.append(total_value / len(x))
    policy.set_training_mode(False)
    if log_std is not None and hasattr(policy, "log_std"):
        with torch.no_grad():
            policy.log_std.fill_(float(log_std))
    if not with_value:
        return FitReport(epochs, losses[0], losses[-1], len(x))
    return FitReport(epochs, losses[0], losses[-1], len(x), value_losses[0], value_losses[-1])
