"""An RLlib export as the rl controller, without ray: the plain-torch actor, folder layouts, clear errors.

The export here is written by hand (`write_export` with random MLP weights), so these tests need
torch only; tests/rl/test_rl_rllib.py checks a real RLlib checkpoint in the Ray venv.
"""

from __future__ import annotations

import itertools
import json
import subprocess
import sys

import numpy as np
import pytest

import controllers
from controllers import rllib_policy
from controllers.rl_policy import FlatMeta, RLPolicy, load_meta
from experiments.rl.envs import EnvSpec

torch = pytest.importorskip("torch")

SPEC = EnvSpec(scenario="toy", max_periods=8, message_size=8)
HIDDEN = 16


def _meta(spec: EnvSpec = SPEC) -> FlatMeta:
    from experiments.rl.rllib_export import flat_meta

    return flat_meta(spec)


def _layers(meta: FlatMeta, seed: int = 0) -> list[dict]:
    gen = torch.Generator().manual_seed(seed)
    sizes = [meta.obs_dim, HIDDEN, HIDDEN, 2 * meta.act_dim]
    layers: list[dict] = []
    for i, (n_in, n_out) in enumerate(itertools.pairwise(sizes)):
        layers.append({"kind": "linear", "weight": torch.randn(n_out, n_in, generator=gen) / np.sqrt(n_in),
                       "bias": torch.randn(n_out, generator=gen) * 0.1})
        if i < len(sizes) - 2:
            layers.append({"kind": "tanh"})
    return layers


def _run_folder(tmp_path, layers=None, meta=None):
    """A run folder as train_rllib leaves it: rllib.json and rllib_checkpoint/ with the export."""
    from experiments.rl.rllib_export import write_export

    meta = meta or _meta()
    folder = tmp_path / "run" / rllib_policy.CHECKPOINT_DIR
    folder.mkdir(parents=True)
    (folder / rllib_policy.RLLIB_MARKER).write_text("{}")
    write_export(_layers(meta) if layers is None else layers, meta, folder)
    (folder.parent / "rllib.json").write_text(json.dumps({"env": SPEC.to_dict()}))
    return folder.parent, meta


def _reference_action(layers: list[dict], obs: np.ndarray, act_dim: int) -> np.ndarray:
    """The Gaussian's mean computed in numpy from the raw weights (float64): what the actor must give."""
    x = obs.astype(np.float64)
    for layer in layers:
        if layer["kind"] == "linear":
            x = layer["weight"].double().numpy() @ x + layer["bias"].double().numpy()
        else:
            x = np.tanh(x)
    return np.clip(x[:act_dim], -1.0, 1.0)


def test_a_run_folder_acts_as_the_exported_mean_through_make_policies(tmp_path):
    run, meta = _run_folder(tmp_path)
    rllib_policy._CACHE.clear()
    env = SPEC.make()
    policies = controllers.make_policies("rl", env, model=str(run))
    layers = _layers(meta)
    obs, _ = env.reset(seed=3)
    for agent in env.possible_agents:
        policies[agent].reset(agent, controllers.spec_for(env, agent))
    assert policies["A"].model is policies["B"].model  # loaded once, shared by every node
    for _ in range(4):
        actions = {}
        for agent in env.agents:
            flat = policies[agent].flat_observation(obs[agent])
            mean = policies[agent].flat_action(obs[agent])
            np.testing.assert_allclose(mean, _reference_action(layers, flat, meta.act_dim), atol=1e-5)
            actions[agent] = policies[agent].act(obs[agent])
            again = policies[agent].act(obs[agent])  # deterministic
            for key, value in policies[agent]._decoder.decode_action(agent, mean).items():
                assert np.array_equal(np.asarray(actions[agent][key]), np.asarray(value)), key
                assert np.array_equal(np.asarray(actions[agent][key]), np.asarray(again[key])), key
        obs, *_ = env.step(actions)
    trace = controllers.run_episode(env, controllers.make_policies("rl", env, model=str(run)), seed=0)
    assert len(trace.snapshots) == SPEC.max_periods


def test_the_checkpoint_folder_itself_and_load_meta(tmp_path):
    run, meta = _run_folder(tmp_path)
    assert load_meta(run) == meta == load_meta(run / rllib_policy.CHECKPOINT_DIR)
    assert meta.algo == "rllib:PPO" and meta.message_size == SPEC.message_size
    policy = RLPolicy(model=run / rllib_policy.CHECKPOINT_DIR)
    assert isinstance(policy, RLPolicy) and policy.meta == meta


def test_folders_that_are_not_an_exported_checkpoint_are_refused(tmp_path):
    with pytest.raises(ValueError, match="is a folder but not an RLlib checkpoint"):
        RLPolicy(model=tmp_path)
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / rllib_policy.RLLIB_MARKER).write_text("{}")
    with pytest.raises(ValueError, match=r"RLlib checkpoint without swarmcontrol_policy.pt.*rllib_export"):
        RLPolicy(model=bare)
    torch.save({"format": "something-else"}, bare / rllib_policy.EXPORT_FILE)
    with pytest.raises(ValueError, match=r"model\.format"):
        RLPolicy(model=bare)


@pytest.mark.parametrize(("edit", "field"), [
    (lambda layers: [layers[0], {"kind": "softplus"}, *layers[2:]], r"model.layers\[1\].kind"),
    (lambda layers: [{**layers[0], "weight": layers[0]["weight"][:, :-1]}, *layers[1:]],
     r"model.layers\[0\]: .*allowed: weight \(out, \d+\)"),
    (lambda layers: layers[:-1], "model.layers: the network ends in 16 outputs"),
])
def test_a_malformed_export_names_the_field(tmp_path, edit, field):
    meta = _meta()
    run, _ = _run_folder(tmp_path, layers=edit(_layers(meta)), meta=meta)
    with pytest.raises(ValueError, match=field):
        RLPolicy(model=run)


def test_a_meta_without_a_field_names_it(tmp_path):
    from experiments.rl.rllib_export import write_export

    run, meta = _run_folder(tmp_path)
    folder = run / rllib_policy.CHECKPOINT_DIR
    write_export(_layers(meta), meta, folder)
    data = torch.load(folder / rllib_policy.EXPORT_FILE, weights_only=True)
    raw = json.loads(data["meta"])
    del raw["message_size"]
    torch.save({**data, "meta": json.dumps(raw)}, folder / rllib_policy.EXPORT_FILE)
    with pytest.raises(ValueError, match=r"model.meta.message_size: missing"):
        RLPolicy(model=run)


def test_an_env_with_another_layout_is_refused_with_the_fields(tmp_path):
    import swarm_env

    run, _ = _run_folder(tmp_path)
    other = swarm_env.parallel_env("s3", physics="kinematic", message_size=SPEC.message_size)
    policy = RLPolicy(model=run)
    with pytest.raises(ValueError, match=r"num_nodes, num_sessions, message_size"):
        policy.reset("S1", controllers.spec_for(other, "S1"))


def test_swarmcontrol_compare_runs_the_folder_as_rl(tmp_path):
    run, _ = _run_folder(tmp_path)
    out = tmp_path / "compare"
    cmd = [sys.executable, "-m", "experiments", "compare", "--scenarios", "toy", "--controllers", "rl", "no_control",
           "--model", str(run), "--seeds", "1", "--periods", "6", "--workers", "1", "--out", str(out),
           "--no-progress"]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    rows = (out / "runs.csv").read_text().splitlines()
    assert sum(",rl," in row for row in rows) == 1
    cmd[cmd.index("--model") + 1] = str(tmp_path)
    bad = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert bad.returncode != 0 and "--model: " in bad.stderr and "not an RLlib checkpoint" in bad.stderr
