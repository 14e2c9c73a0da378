"""RLlib: two PPO iterations with one shared policy on a local Ray instance (marker ``rllib``)."""

from __future__ import annotations

import json

import pytest

from experiments.rl.envs import EnvSpec

pytestmark = [pytest.mark.rllib, pytest.mark.slow]


def test_two_rllib_iterations_on_a_local_ray_instance(tmp_path):
    pytest.importorskip("ray.rllib")
    from experiments.rl.rllib_train import make_rllib_env, train_rllib

    spec = EnvSpec(scenario="toy", max_periods=10, message_size=8)
    env = make_rllib_env({**spec.to_dict(), "seed": 0})
    assert set(env.observation_space) == set(env.possible_agents) == {"A", "B", "C", "D", "E"}
    summary = train_rllib(spec, iterations=2, seed=0, out=tmp_path, progress=False,
                          train_batch_size=100, minibatch_size=50, num_epochs=1)
    rows = summary["iterations"]
    assert [r["iteration"] for r in rows] == [1, 2]
    assert rows[0]["env_steps_sampled"] >= 100 and rows[1]["env_steps_sampled"] > rows[0]["env_steps_sampled"]
    assert rows[1]["agent_steps_sampled"] == pytest.approx(5 * rows[1]["env_steps_sampled"])  # 5 agents, all act
    assert rows[1]["episode_return_mean"] is not None  # 10-period episodes finished inside the batches
    saved = json.loads((tmp_path / "rllib.json").read_text())
    assert saved["iterations"] == rows and (tmp_path / "rllib_checkpoint").is_dir()
