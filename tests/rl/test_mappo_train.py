"""MAPPO/IPPO training end to end on toy: checkpoints, the ``rl`` controller, seeds, resume, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import controllers  # noqa: E402
import swarm_env  # noqa: E402
from controllers.mappo_policy import MappoPolicy, read_checkpoint  # noqa: E402
from experiments import train as train_cli  # noqa: E402
from experiments.rl.mappo import MappoConfig, latest_checkpoint, train  # noqa: E402
from swarm_env.errors import LayoutError  # noqa: E402

TINY = {"scenario": "toy", "max_periods": 10, "num_envs": 1, "timesteps": 250, "eval_every": 10**6,
        "checkpoint_every": 100, "eval_seeds": (100,), "hidden": 32, "epochs": 2, "minibatches": 2}


def _train(tmp_path, name: str, resume: bool = False, **changes):
    config = MappoConfig.from_dict({**TINY, "out": str(tmp_path / name), **changes})
    return config, train(config, resume=resume, progress=False)


def _params(path) -> dict[str, np.ndarray]:
    data = read_checkpoint(path)
    out = {f"actor.{k}": v.numpy() for k, v in data["actor"].items()}
    out.update({f"critic.{k}": v.numpy() for k, v in data["trainer"]["critic"].items()})
    return out


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("mappo")
    config, summary = _train(tmp, "a")
    return config, summary, tmp / "a"


def test_a_tiny_run_writes_the_documented_files(run):
    config, summary, out = run
    assert summary["timesteps"] == 250 and summary["env_steps"] == 50 and summary["updates"] == 5
    for name in ("config.json", "curve.csv", "model.pt", "summary.json"):
        assert (out / name).is_file(), name
    assert latest_checkpoint(out).name == "model_250.pt"
    names = sorted(p.name for p in (out / "checkpoints").glob("*.pt"))
    assert names == ["model_0.pt", "model_100.pt", "model_200.pt", "model_250.pt"]  # untrained, every 100, the end
    rows = (out / "curve.csv").read_text().splitlines()
    assert len(rows) == 1 + 1 + 5  # header, the untrained policy, one row per update
    assert MappoConfig.from_dict(json.loads((out / "config.json").read_text())) == config
    assert summary["final_eval_geo_mean_kbps"] > 0


def test_the_model_runs_as_the_rl_controller(run):
    _, summary, out = run
    model = out / "model.pt"
    policy = controllers.RLPolicy(model=model)
    assert isinstance(policy, MappoPolicy) and policy.meta.algo == "mappo"
    env = swarm_env.parallel_env("toy", max_periods=10, message_size=policy.meta.message_size)
    policies = controllers.make_policies("rl", env, model=str(model))
    trace = controllers.run_episode(env, policies, seed=100)
    assert np.asarray(trace.throughput_bps()).shape[0] == 10
    # the trainer's own evaluation is this controller on the same seed
    from experiments.rl.mappo_eval import trace_geo_mean_kbps
    assert trace_geo_mean_kbps(trace) == pytest.approx(summary["final_eval_geo_mean_kbps"], rel=1e-3)


def test_a_toy_model_runs_on_s3_unchanged(run):
    model = run[2] / "model.pt"
    env = swarm_env.parallel_env("s3", max_periods=3, message_size=8)
    trace = controllers.run_episode(env, controllers.make_policies("rl", env, model=str(model)), seed=0)
    assert np.asarray(trace.throughput_bps()).shape[0] == 3


def test_same_seed_same_parameters_other_seed_other_parameters(run, tmp_path):
    _train(tmp_path, "b")
    a, b = _params(run[2] / "model.pt"), _params(tmp_path / "b" / "model.pt")
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    _train(tmp_path, "c", seed=1)
    c = _params(tmp_path / "c" / "model.pt")
    assert any(not np.array_equal(a[k], c[k]) for k in a)


def test_resume_continues_to_the_same_parameters(run, tmp_path):
    _train(tmp_path, "r", timesteps=100)
    _, summary = _train(tmp_path, "r", resume=True, timesteps=250)
    assert summary["resumed_from"].endswith("model_100.pt") and summary["timesteps"] == 250
    a, r = _params(run[2] / "model.pt"), _params(tmp_path / "r" / "model.pt")
    for key in a:
        np.testing.assert_array_equal(a[key], r[key], err_msg=key)
    with pytest.raises(ValueError, match="--out"):
        _train(tmp_path, "r")  # a folder with checkpoints needs --resume


def test_ippo_trains_with_a_critic_on_the_observation_alone(tmp_path):
    _, summary = _train(tmp_path, "i", algo="ippo", timesteps=100)
    data = read_checkpoint(tmp_path / "i" / "model.pt")
    layout_obs = swarm_env.rl_env("toy").layout.observation_size
    assert data["algo"] == "ippo"
    assert data["trainer"]["critic"]["body.0.weight"].shape[1] == layout_obs  # MAPPO's adds env.state()
    assert summary["timesteps"] == 100


def test_mappo_critic_reads_the_global_state(run):
    data = read_checkpoint(run[2] / "model.pt")
    env = swarm_env.rl_env("toy")
    env.reset(seed=0)
    width = env.layout.observation_size + np.asarray(env.state()).size
    assert data["trainer"]["critic"]["body.0.weight"].shape[1] == width


# --- bad input -------------------------------------------------------------------------------------

def test_a_model_whose_layout_does_not_fit_is_refused_naming_the_field(run):
    model = str(run[2] / "model.pt")
    env = swarm_env.parallel_env("toy", max_periods=3, message_size=4)
    with pytest.raises(LayoutError, match=r"layout\.message_size"):
        controllers.run_episode(env, controllers.make_policies("rl", env, model=model), seed=0)
    fdm = swarm_env.parallel_env("s3_fdm", max_periods=3, message_size=8)
    with pytest.raises(LayoutError, match=r"layout\.sub_band_choices"):
        controllers.run_episode(fdm, controllers.make_policies("rl", fdm, model=model), seed=0)


def test_a_checkpoint_whose_actor_does_not_match_its_layout_is_refused(run, tmp_path):
    data = read_checkpoint(run[2] / "model.pt")
    data["layout"] = {**data["layout"], "neighbor_slots": 4}
    bad = tmp_path / "bad.pt"
    torch.save(data, bad)
    with pytest.raises(ValueError, match=r"model\.actor_shape\.obs_size"):
        controllers.RLPolicy(model=bad)
    del data["actor"]
    torch.save(data, bad)
    with pytest.raises(ValueError, match=r"model\.actor"):
        controllers.RLPolicy(model=bad)


@pytest.mark.parametrize(("options", "field"), [
    ({"algo": "a2c"}, "algo"), ({"gamma": 1.5}, "gamma"), ({"num_envs": 0}, "num_envs"),
    ({"learning_rate": "fast"}, "learning_rate"), ({"bogus": 1}, "config.bogus"),
])
def test_bad_config_values_name_the_field(options, field, tmp_path):
    with pytest.raises(ValueError, match=rf"^{field}: "):
        MappoConfig.from_dict({**TINY, "out": str(tmp_path), **options})


def _cli(capsys, *argv: str) -> tuple[int, str]:
    code = train_cli.main(list(argv))
    return code, capsys.readouterr().err


def test_the_trainer_cli_refuses_bad_input_naming_the_option(capsys, tmp_path):
    out = str(tmp_path / "cli")
    base = ("--algo", "mappo", "--scenario", "toy", "--out", out, "--quiet")
    code, err = _cli(capsys, *base, "--view", "flat")
    assert code == 2 and "--view: got 'flat'" in err
    code, err = _cli(capsys, "--algo", "PPO", "--view", "rl", "--out", out, "--quiet")
    assert code == 2 and "--view: got 'rl'" in err
    code, err = _cli(capsys, *base, "--algo-kwargs", '{"bogus": 1}')
    assert code == 2 and "algo_kwargs.bogus" in err
    code, err = _cli(capsys, *base, "--algo-kwargs", '{"seed": 3}')
    assert code == 2 and "algo_kwargs.seed" in err
    code, err = _cli(capsys, *base, "--env-options", '{"neighbour_slots": 3}', "--timesteps", "50")
    assert code == 2 and "neighbour_slots" in err
    code, err = _cli(capsys, *base, "--device", "tpu")
    assert code == 2 and "--device: got 'tpu'" in err
    code, err = _cli(capsys, *base, "--resume")
    assert code == 2 and "--resume" in err


def test_the_trainer_cli_trains_from_scratch_and_resumes(capsys, tmp_path):
    out = str(tmp_path / "cli")
    args = ("--algo", "ippo", "--view", "rl", "--from-scratch", "--scenario", "toy", "--periods", "10", "--out", out,
            "--quiet", "--algo-kwargs", '{"num_envs": 1, "hidden": 16, "epochs": 1}', "--eval-seeds", "100")
    assert train_cli.main([*args, "--timesteps", "50"]) == 0
    assert json.loads((tmp_path / "cli" / "config.json").read_text())["algo"] == "ippo"
    assert train_cli.main(["--resume", "--out", out, "--quiet", "--timesteps", "100", "--algo", "ippo"]) == 0
    summary = json.loads((tmp_path / "cli" / "summary.json").read_text())
    assert summary["timesteps"] == 100 and summary["resumed_from"].endswith("model_50.pt")
    capsys.readouterr()


@pytest.mark.parametrize("scenario", ["toy_fdm", "s3"])
def test_a_batched_rollout_equals_the_copies_rollout(scenario):
    """The same actor and generator: one batched env of E worlds plays the same episodes as E copies."""
    import torch

    from controllers.mappo_actor import Actor, ActorShape
    from experiments.rl.mappo_rollout import collect, collect_batched

    config = MappoConfig.from_dict({**TINY, "scenario": scenario, "num_envs": 3, "out": "unused"})
    copies = [config.make_env() for _ in range(3)]
    batched = config.make_batched_env()
    torch.manual_seed(0)
    actor = Actor(ActorShape.of(copies[0].layout, hidden=16))
    seeds = [5, 6, 7]
    a = collect(copies, seeds, actor, 0.2, torch.Generator().manual_seed(1), "cpu")
    b = collect_batched(batched, seeds, actor, 0.2, torch.Generator().manual_seed(1), "cpu")
    for name in ("obs", "state", "cont", "logp", "reward"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-5, atol=1e-6, err_msg=name)
    for name in ("mask", "disc"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    assert a.obs.shape[0] == config.max_periods + 1


def test_batched_training_gives_the_parameters_of_unbatched_training(run, tmp_path):
    _, _, folder = run
    _train(tmp_path, "batched", batched=True)
    want, got = _params(folder / "model.pt"), _params(tmp_path / "batched" / "model.pt")
    assert want.keys() == got.keys()
    for key in want:
        np.testing.assert_allclose(got[key], want[key], rtol=1e-4, atol=1e-6, err_msg=key)
