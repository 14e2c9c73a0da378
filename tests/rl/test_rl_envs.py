"""SuperSuit vector envs for shared-parameter training: seeding, 1 vs 2 worker processes, episode streams."""

from __future__ import annotations

import numpy as np
import pytest

from experiments.rl.envs import EnvSpec, episode_seed, make_vec_env

pytest.importorskip("supersuit")
pytest.importorskip("stable_baselines3")

SPEC = EnvSpec(scenario="toy", max_periods=6, message_size=8)


def _rollout(num_cpus: int, seed: int, steps: int = 14, spec: EnvSpec = SPEC
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    vec = make_vec_env(spec, num_envs=2, num_cpus=num_cpus, seed=seed)
    try:
        rng = np.random.default_rng(7)
        obs = [vec.reset()]
        rewards, dones = [], []
        for _ in range(steps):  # 14 steps of 6-period episodes: two automatic resets
            o, r, d, _ = vec.step(rng.uniform(-1, 1, (vec.num_envs, *vec.action_space.shape)).astype(np.float32))
            obs.append(o)
            rewards.append(r)
            dones.append(d)
        return np.stack(obs), np.stack(rewards), np.stack(dones)
    finally:
        vec.close()


def test_one_row_per_agent_per_copy_with_the_flat_spaces():
    vec = make_vec_env(SPEC, num_envs=2, num_cpus=1, seed=0)
    try:
        flat = SPEC.make_flat()
        assert vec.num_envs == 2 * len(flat.possible_agents)
        assert vec.observation_space == flat.observation_space("A")
        assert vec.action_space == flat.action_space("A")
        assert vec.reset().shape == (vec.num_envs, *flat.observation_space("A").shape)
    finally:
        vec.close()


def test_two_worker_processes_step_the_same_episodes_as_one():
    obs1, rew1, done1 = _rollout(num_cpus=1, seed=3)
    obs2, rew2, done2 = _rollout(num_cpus=2, seed=3)
    assert done1[5].all() and done1[11].all() and not done1[:5].any()  # every agent truncates at period 6
    assert np.array_equal(done1, done2)
    assert np.allclose(obs1, obs2) and np.allclose(rew1, rew2)


def test_the_seed_makes_training_data_reproducible_and_different_seeds_differ():
    s3 = EnvSpec(scenario="s3", max_periods=6, message_size=8)  # the toy's layout does not depend on the seed
    first = _rollout(num_cpus=1, seed=11, steps=7, spec=s3)
    again = _rollout(num_cpus=1, seed=11, steps=7, spec=s3)
    other = _rollout(num_cpus=1, seed=12, steps=7, spec=s3)
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    assert not np.array_equal(first[0], other[0])


def test_episode_seeds_follow_a_stream_from_the_first_seed():
    assert episode_seed(5, 0) == 5
    stream = [episode_seed(5, k) for k in range(1, 6)]
    assert len(set(stream)) == 5 and stream == [episode_seed(5, k) for k in range(1, 6)]
    assert stream != [episode_seed(6, k) for k in range(1, 6)]


def test_bad_vector_options_name_the_field():
    with pytest.raises(ValueError, match="num_cpus"):
        make_vec_env(SPEC, num_envs=2, num_cpus=0)
    with pytest.raises(ValueError, match="num_envs"):
        make_vec_env(SPEC, num_envs=0)
    with pytest.raises(ValueError, match="physics"):
        EnvSpec(physics="mujoco")
