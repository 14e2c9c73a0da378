"""The batched world as an SB3 VecEnv: one sub-env per (world, agent), compared with single RL envs."""

from __future__ import annotations

import numpy as np
import pytest

import swarm_env

pytest.importorskip("stable_baselines3")

from swarm_env.batched.vec_env import BatchedVecEnv, discrete_from_bins


def test_bins_by_hand():
    nvec = np.array([3, 3, 3, 3, 2])
    got = discrete_from_bins(np.array([-1.0, -0.34, -0.33, 1.0, 0.0]), nvec)
    assert got.tolist() == [0, 0, 1, 2, 1]


def test_vec_env_layout_episodes_and_terminal_observation():
    worlds, cycles = 3, 4
    venv = BatchedVecEnv(swarm_env.batched_env("toy_fdm", num_worlds=worlds, max_cycles=cycles))
    singles = [swarm_env.rl_env("toy_fdm", max_cycles=cycles) for _ in range(worlds)]
    n = len(singles[0].possible_agents)
    assert venv.num_envs == worlds * n
    venv.seed(7)
    obs = venv.reset()
    s_obs = [s.reset(seed=7 + k)[0] for k, s in enumerate(singles)]
    for k in range(worlds):
        for i, a in enumerate(singles[k].possible_agents):
            np.testing.assert_allclose(obs[k * n + i], s_obs[k][a]["observation"], rtol=1e-6, atol=1e-7)
    lay = singles[0].layout
    # the neutral action: zeros, and every discrete entry in its last bin (keep)
    action = np.zeros((venv.num_envs, lay.continuous_size + len(lay.discrete_nvec)))
    action[:, lay.continuous_size:] = 1.0
    for _ in range(cycles):
        obs, rewards, dones, infos = venv.step(action)
        outs = [s.step({a: s.neutral_action(a) for a in s.agents}) for s in singles]
        for k, (o, r, _, trunc, _) in enumerate(outs):
            for i, a in enumerate(singles[k].possible_agents):
                assert rewards[k * n + i] == pytest.approx(r[a], rel=1e-6)
                assert dones[k * n + i] == trunc[a]
                if trunc[a]:
                    np.testing.assert_allclose(infos[k * n + i]["terminal_observation"], o[a]["observation"],
                                               rtol=1e-6, atol=1e-7)
                    assert infos[k * n + i]["TimeLimit.truncated"]
    assert dones.all()
    masks = venv.action_masks()
    assert masks.shape == (venv.num_envs, int(np.sum(lay.discrete_nvec)))


def test_sb3_ppo_trains_on_it():
    from stable_baselines3 import PPO

    venv = BatchedVecEnv(swarm_env.batched_env("toy_fdm", num_worlds=4, max_cycles=8))
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=80, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=2 * 8 * venv.num_envs)
    assert model.num_timesteps >= 2 * 8 * venv.num_envs


def test_gymnasium_vector_env_same_step_autoreset():
    from gymnasium.vector import AutoresetMode

    from swarm_env.batched.gym_vector import BatchedGymVectorEnv

    worlds, cycles = 2, 3
    envs = BatchedGymVectorEnv(swarm_env.batched_env("toy_fdm", num_worlds=worlds, max_cycles=cycles))
    singles = [swarm_env.rl_env("toy_fdm", max_cycles=cycles) for _ in range(worlds)]
    n = len(singles[0].possible_agents)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs, _ = envs.reset(seed=3)
    assert obs["observation"].shape == (worlds * n, singles[0].layout.observation_size)
    assert envs.observation_space.contains(obs)
    s_obs = [s.reset(seed=3 + k)[0] for k, s in enumerate(singles)]
    for k in range(worlds):
        for i, a in enumerate(singles[k].possible_agents):
            np.testing.assert_array_equal(obs["action_mask"][k * n + i], s_obs[k][a]["action_mask"])
    for _ in range(cycles):
        neutral = {key: np.stack([singles[0].neutral_action(a)[key] for a in singles[0].possible_agents] * worlds)
                   for key in ("continuous", "discrete")}
        obs, rewards, terms, truncs, infos = envs.step(neutral)
        outs = [s.step({a: s.neutral_action(a) for a in s.agents}) for s in singles]
    assert truncs.all() and not terms.any() and infos["_final_obs"].all()
    for k, (o, r, _, _, _) in enumerate(outs):
        for i, a in enumerate(singles[k].possible_agents):
            np.testing.assert_allclose(infos["final_obs"]["observation"][k * n + i], o[a]["observation"],
                                       rtol=1e-6, atol=1e-7)
            assert rewards[k * n + i] == pytest.approx(r[a], rel=1e-6)
    again = [s.reset(seed=3 + k + worlds)[0] for k, s in enumerate(singles)]  # the next episode's first obs
    for k in range(worlds):
        for i, a in enumerate(singles[k].possible_agents):
            np.testing.assert_allclose(obs["observation"][k * n + i], again[k][a]["observation"], rtol=1e-6, atol=1e-7)


def test_a_wrong_action_shape_is_named():
    from swarm_env.errors import ActionError

    venv = BatchedVecEnv(swarm_env.batched_env("toy_fdm", num_worlds=2))
    venv.reset()
    with pytest.raises(ActionError, match=r"actions\.shape: got \(3, 2\)"):
        venv.step_async(np.zeros((3, 2)))
