"""The RL policy: the wrapper's exact observation/action maps, save → load → act, locality, valid actions."""

from __future__ import annotations

import copy
import zipfile

import numpy as np
import pytest

import controllers
import swarm_env
from controllers.rl_policy import META_MEMBER, FlatMeta, RLPolicy, algorithm_class, load_meta, save_model
from swarm_env.wrappers import FlatParallelEnv


class LinearModel:
    """A torch-free stand-in with SB3's ``predict`` signature: a fixed random linear map + tanh."""

    def __init__(self, obs_dim: int, act_dim: int, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        self.w = rng.normal(0.0, 1.0 / np.sqrt(obs_dim), (act_dim, obs_dim))

    def predict(self, obs, deterministic=True):
        return np.tanh(self.w @ np.asarray(obs, dtype=np.float64)).astype(np.float32), None


def _flat(scenario: str = "toy", periods: int = 12) -> FlatParallelEnv:
    return FlatParallelEnv(swarm_env.parallel_env(scenario, physics="kinematic", max_periods=periods))


def _stub_policies(flat: FlatParallelEnv) -> tuple[dict[str, RLPolicy], LinearModel]:
    agent = flat.possible_agents[0]
    model = LinearModel(flat.observation_space(agent).shape[0], flat.action_space(agent).shape[0])
    meta = FlatMeta.of(flat, "PPO")
    return {a: RLPolicy(model, meta=meta) for a in flat.possible_agents}, model


def test_observation_and_action_maps_are_the_flat_wrappers():
    flat = _flat("s3")
    policies, model = _stub_policies(flat)
    inner = flat.env
    obs, _ = inner.reset(seed=4)
    for agent in inner.possible_agents:
        policies[agent].reset(agent, controllers.spec_for(inner, agent))
    for _ in range(6):
        actions = {}
        for agent in inner.agents:
            mine = policies[agent].flat_observation(obs[agent])
            assert np.array_equal(mine, flat.flatten_observation(agent, obs[agent])), agent
            actions[agent] = policies[agent].act(obs[agent])
            expected = flat.decode_action(agent, model.predict(mine)[0])
            for key, value in expected.items():
                assert np.array_equal(np.asarray(actions[agent][key]), np.asarray(value)), (agent, key)
        obs, *_ = inner.step(actions)


def test_a_model_for_another_layout_is_refused_with_the_fields():
    flat = _flat("toy")
    policies, _ = _stub_policies(flat)
    other = swarm_env.parallel_env("s3", physics="kinematic")
    with pytest.raises(ValueError, match=r"num_nodes, num_sessions, message_size.*\(5, 2, 8\)"):
        policies["A"].reset("S1", controllers.spec_for(other, "S1"))
    with pytest.raises(ValueError, match="meta"):
        RLPolicy(LinearModel(3, 3))


def test_rl_is_registered_and_importing_controllers_needs_no_torch():
    import subprocess
    import sys

    code = "import sys, controllers; assert 'rl' in controllers.policy_names(); print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# --- with a real SB3 model -----------------------------------------------------------------------

@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny PPO on s5 (one short rollout), saved with its meta."""
    pytest.importorskip("torch")
    sb3 = pytest.importorskip("stable_baselines3")
    pytest.importorskip("supersuit")
    from experiments.rl.envs import EnvSpec, make_vec_env

    spec = EnvSpec(scenario="s5", max_periods=16, message_size=8)
    vec = make_vec_env(spec, num_envs=1, num_cpus=1, seed=0)
    model = sb3.PPO("MlpPolicy", vec, n_steps=16, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(128)
    vec.close()
    flat = spec.make_flat()
    meta = FlatMeta.of(flat, "PPO", spec.env_options())
    path = save_model(model, tmp_path_factory.mktemp("rl") / "model", meta)
    return spec, model, meta, path


def test_save_then_load_then_act_gives_identical_actions(trained):
    from controllers import rl_policy

    spec, model, meta, path = trained
    assert path.suffix == ".zip" and load_meta(path) == meta
    rl_policy._CACHE.clear()
    env = spec.make()
    loaded = controllers.make_policies("rl", env, model=str(path))
    live = {a: RLPolicy(model, meta=meta) for a in env.possible_agents}
    obs, _ = env.reset(seed=2)
    for agent in env.possible_agents:
        loaded[agent].reset(agent, controllers.spec_for(env, agent))
        live[agent].reset(agent, controllers.spec_for(env, agent))
    assert loaded["S1"].model is not model and loaded["S1"].model is loaded["D2"].model  # loaded once, shared
    for _ in range(8):
        actions = {a: loaded[a].act(obs[a]) for a in env.agents}
        for agent in env.agents:
            again = loaded[agent].act(obs[agent])  # deterministic inference
            reference = live[agent].act(obs[agent])
            for key in actions[agent]:
                assert np.array_equal(np.asarray(actions[agent][key]), np.asarray(reference[key])), key
                assert np.array_equal(np.asarray(actions[agent][key]), np.asarray(again[key])), key
        obs, *_ = env.step(actions)


def test_rl_actions_depend_only_on_the_observation(trained):
    spec, _, _, path = trained
    env = spec.make()
    policies = controllers.make_policies("rl", env, model=str(path))
    trace = controllers.run_episode(env, policies, seed=1, max_steps=5)
    assert trace.snapshots
    obs = env._observations()
    agent = "R1"
    twin = copy.deepcopy(policies[agent])
    before = policies[agent].act(obs[agent])
    world = env._world
    world.positions_m[world.scenario.index_of("R3")] += 3.0
    world.queues_bits[:, world.scenario.index_of("S2")] += 1e5
    world.tx_power_dbm[world.scenario.index_of("D1")] = -20.0
    after = twin.act(obs[agent])
    for key in before:
        assert np.array_equal(np.asarray(before[key]), np.asarray(after[key])), key


def test_rl_actions_are_valid_all_episode(trained):
    spec, _, _, path = trained
    env = spec.make()
    trace = controllers.run_episode(env, controllers.make_policies("rl", env, model=str(path)), seed=3)
    assert len(trace.actions) == spec.max_periods
    for actions in trace.actions:
        for agent, action in actions.items():
            space = env.action_space(agent)
            for key, value in action.items():
                assert np.all(np.isfinite(np.asarray(value, dtype=float))), (agent, key)
            assert space.contains({k: (np.asarray(v, dtype=space[k].dtype) if k != "motion_mode" else v)
                                   for k, v in action.items()}), agent


def test_a_bare_sb3_zip_and_unknown_algorithms_are_refused(trained, tmp_path):
    _, model, _, _ = trained
    bare = tmp_path / "bare.zip"
    model.save(str(bare))
    with zipfile.ZipFile(bare) as archive:
        assert META_MEMBER not in archive.namelist()
    with pytest.raises(ValueError, match="observation bounds"):
        RLPolicy(bare)
    with pytest.raises(FileNotFoundError, match="model"):
        RLPolicy(tmp_path / "missing.zip")
    with pytest.raises(ValueError, match=r"algo: got 'PPX'.*PPO"):
        algorithm_class("PPX")
    assert algorithm_class("sac").__name__ == "SAC"
