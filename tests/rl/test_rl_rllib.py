"""RLlib: two PPO iterations with one shared policy on a local Ray instance, then the checkpoint as ``rl``.

Marker ``rllib`` (and ``slow``, so the default run deselects them); they skip without ray. Run them
in the Ray venv: ``.venv-ray/bin/python -m pytest -q -m rllib tests/rl`` (docs/rl.md).
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

import controllers
from controllers import rllib_policy
from controllers.rl_policy import RLPolicy
from experiments.rl.envs import EnvSpec
from swarm_env.wrappers import FlatParallelEnv

pytestmark = [pytest.mark.rllib, pytest.mark.slow]

SPEC = EnvSpec(scenario="toy", max_periods=10, message_size=8)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """2 PPO iterations on the toy, saved (checkpoint + export) in a run folder."""
    pytest.importorskip("ray.rllib")
    from experiments.rl.rllib_train import train_rllib

    out = tmp_path_factory.mktemp("rllib")
    summary = train_rllib(SPEC, iterations=2, seed=0, out=out, progress=False,
                          train_batch_size=100, minibatch_size=50, num_epochs=1)
    return out, summary


def _flat_observations(steps: int = 4) -> tuple[np.ndarray, list]:
    """Flat observations of every agent as training saw them (FlatParallelEnv), with the Dict ones."""
    inner = SPEC.make()
    flat = FlatParallelEnv(inner)
    obs, _ = inner.reset(seed=5)
    rng = np.random.default_rng(0)
    rows, dicts = [], []
    for _ in range(steps):
        for agent in inner.agents:
            rows.append(flat.flatten_observation(agent, obs[agent]))
            dicts.append((agent, obs[agent]))
        actions = {a: flat.decode_action(a, rng.uniform(-1, 1, flat.action_space(a).shape)) for a in inner.agents}
        obs, *_ = inner.step(actions)
    return np.asarray(rows), dicts


def test_two_rllib_iterations_on_a_local_ray_instance(trained):
    from experiments.rl.rllib_train import make_rllib_env

    out, summary = trained
    env = make_rllib_env({**SPEC.to_dict(), "seed": 0})
    assert set(env.observation_space) == set(env.possible_agents) == {"A", "B", "C", "D", "E"}
    rows = summary["iterations"]
    assert [r["iteration"] for r in rows] == [1, 2]
    assert rows[0]["env_steps_sampled"] >= 100 and rows[1]["env_steps_sampled"] > rows[0]["env_steps_sampled"]
    assert rows[1]["agent_steps_sampled"] == pytest.approx(5 * rows[1]["env_steps_sampled"])  # 5 agents, all act
    assert rows[1]["episode_return_mean"] is not None  # 10-period episodes finished inside the batches
    saved = json.loads((out / "rllib.json").read_text())
    assert saved["iterations"] == rows and (out / "rllib_checkpoint").is_dir()
    assert (out / "rllib_checkpoint" / rllib_policy.EXPORT_FILE).is_file()


def test_the_plain_torch_actor_equals_rllibs_forward_and_deterministic_action(trained):
    from ray.rllib.core.rl_module.rl_module import RLModule

    from experiments.rl.rllib_export import MODULE_PATH, deterministic_actions, module_dist_inputs

    out, _ = trained
    module = RLModule.from_checkpoint(str((out / "rllib_checkpoint").joinpath(*MODULE_PATH, "shared")))
    actor, meta = rllib_policy.load_rllib(out)
    obs, dicts = _flat_observations()
    theirs = module_dist_inputs(module, obs)
    np.testing.assert_allclose(actor.action_dist_inputs(obs), theirs, rtol=0, atol=1e-6)
    mode = np.clip(deterministic_actions(module, theirs), -1.0, 1.0)
    np.testing.assert_allclose(actor.predict(obs)[0], mode, rtol=0, atol=1e-6)
    env = SPEC.make()
    policy = RLPolicy(model=out)
    for row, (agent, observation) in zip(obs, dicts, strict=True):
        policy.reset(agent, controllers.spec_for(env, agent))
        assert np.array_equal(policy.flat_observation(observation), row)  # the view exactly as training saw it
    assert meta.obs_dim == obs.shape[1]


def test_the_checkpoint_runs_as_the_rl_controller(trained):
    out, _ = trained
    env = SPEC.make()
    for model in (out, out / "rllib_checkpoint"):
        trace = controllers.run_episode(env, controllers.make_policies("rl", env, model=str(model)), seed=0)
        assert len(trace.snapshots) == SPEC.max_periods


def test_swarmcontrol_compare_takes_the_checkpoint_as_rl(trained, tmp_path):
    out, _ = trained
    cmd = [sys.executable, "-m", "experiments", "compare", "--scenarios", "toy", "--controllers", "rl", "no_control",
           "--model", str(out), "--seeds", "1", "--periods", "10", "--workers", "1", "--out", str(tmp_path / "cmp"),
           "--no-progress"]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    with open(tmp_path / "cmp" / "runs.csv", newline="") as handle:
        rl = [row for row in csv.DictReader(handle) if row["controller"] == "rl"]
    assert len(rl) == 1 and rl[0]["message_size"] == str(SPEC.message_size) and rl[0]["policy_failures"] == "0"
