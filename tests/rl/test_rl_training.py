"""Training: behaviour cloning, a short seeded run that beats a random policy, checkpoints and resume, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from experiments.rl.envs import EnvSpec

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")
pytest.importorskip("supersuit")

from experiments import train as train_cli
from experiments.rl.sb3_train import TrainConfig, train

TOY = EnvSpec(scenario="toy", max_periods=40)


def test_behaviour_cloning_reproduces_the_teachers_discrete_choices():
    import stable_baselines3 as sb3

    from experiments.rl.bc import collect, fit
    from experiments.rl.envs import make_vec_env

    demos = collect(TOY, seeds=[0, 1], teacher="swarmcontrol")
    flat = TOY.make_flat()
    assert len(demos) == 2 * TOY.max_periods * len(flat.possible_agents)
    assert demos.observations.shape[1] == flat.observation_space("A").shape[0]
    assert np.abs(demos.actions).max() <= 1.0
    vec = make_vec_env(TOY, num_envs=1, seed=0)
    model = sb3.PPO("MlpPolicy", vec, n_steps=32, batch_size=80, seed=0, device="cpu")
    report = fit(model, demos, epochs=100, seed=0)
    vec.close()
    assert report.final_loss < 0.25 * report.first_loss
    assert model.policy.log_std.detach().mean().item() == pytest.approx(-1.0)
    predicted, _ = model.predict(demos.observations, deterministic=True)
    agent = "A"
    hops_teacher = [flat.decode_action(agent, a)["next_hop"] for a in demos.actions]
    hops_clone = [flat.decode_action(agent, a)["next_hop"] for a in predicted]
    agree = np.mean([np.array_equal(t, c) for t, c in zip(hops_teacher, hops_clone, strict=True)])
    assert agree > 0.9


def test_a_short_seeded_run_beats_a_random_policy_and_is_reported_beside_the_baselines(tmp_path):
    """The CI version of the 'must show' run: BC warm start (2 episodes) + 2.4k PPO timesteps on the toy."""
    config = TrainConfig(env=TOY, timesteps=2000, seed=0, out=str(tmp_path / "run"), bc_episodes=2,
                         eval_seeds=(100, 101), eval_schemes=("random", "no_control", "swarmcontrol"))
    result = train(config, progress=False)
    res = result.results
    assert set(res) == {"random", "no_control", "swarmcontrol", "rl"}
    assert res["rl"]["seeds"] == res["random"]["seeds"] == [100, 101]
    assert res["rl"]["mean_return"] > res["random"]["mean_return"] + 100.0
    assert result.timesteps >= 2000
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["results"]["rl"]["mean_return"] == pytest.approx(res["rl"]["mean_return"])
    assert (tmp_path / "run" / "model.zip").is_file()
    assert list((tmp_path / "run" / "tb").glob("PPO_1/events.out.tfevents.*"))
    header = (tmp_path / "run" / "tb" / "PPO_1" / "progress.csv").read_text().splitlines()[0].split(",")
    assert {"rollout/ep_rew_mean", "train/loss"} <= set(header)


def test_resume_continues_the_timestep_count_from_the_newest_checkpoint(tmp_path):
    out = tmp_path / "run"
    small = EnvSpec(scenario="toy", max_periods=8, message_size=8)
    config = TrainConfig(env=small, timesteps=320, seed=1, out=str(out), num_envs=1, eval_seeds=(0,),
                         eval_schemes=("random",), checkpoint_every=160, eval_every=160,
                         algo_kwargs={"n_steps": 32, "batch_size": 80})
    first = train(config, progress=False)
    assert first.timesteps == 320
    names = sorted(p.name for p in (out / "checkpoints").glob("model_*.zip"))
    assert names == ["model_160.zip", "model_320.zip"]
    evals = [json.loads(line)["timesteps"] for line in (out / "eval.jsonl").read_text().splitlines()]
    assert evals == [0, 160, 320]
    csv_before = (out / "tb" / "PPO_1" / "progress.csv").read_text()
    columns = set(csv_before.split("\n")[0].split(","))
    assert {"eval/rl_return", "eval/random_return", "eval/rl_throughput_kbps"} <= columns
    with pytest.raises(ValueError, match="already holds a run"):
        train(config, progress=False)
    rc = train_cli.main(["--resume", "--out", str(out), "--timesteps", "640", "--quiet"])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["timesteps"] == 640 and summary["resumed_from"].endswith("model_320.zip")
    assert (out / "checkpoints" / "model_640.zip").is_file()
    assert not list((out / "tb").glob("PPO_2"))  # the TensorBoard run continues in PPO_1
    assert (out / "tb" / "PPO_1" / "progress.until_320.csv").read_text() == csv_before
    evals = [json.loads(line)["timesteps"] for line in (out / "eval.jsonl").read_text().splitlines()]
    assert evals == [0, 160, 320, 480, 640]


def test_the_cli_names_bad_options(tmp_path, capsys):
    assert train_cli.main(["--algo", "PPX", "--out", str(tmp_path / "x"), "--quiet"]) == 2
    assert "algo: got 'PPX'" in capsys.readouterr().err
    # every refusal is one line and exit status 2 (a SystemExit with the message used to exit 1)
    assert train_cli.main(["--eval-seeds", "a,b", "--out", str(tmp_path / "y")]) == 2
    assert "error: --eval-seeds: got 'a,b'" in capsys.readouterr().err
    assert train_cli.main(["--env-options", "[1]", "--out", str(tmp_path / "w")]) == 2
    assert "error: --env-options: got '[1]'; allowed: a JSON object" in capsys.readouterr().err
    # smaller than the baselines evaluated in the same env need: refused before training, not after it
    assert train_cli.main(["--message-size", "3", "--out", str(tmp_path / "m"), "--quiet"]) == 2
    assert capsys.readouterr().err.strip().startswith("error: --message-size: got 3; allowed: an integer >= ")
    assert not (tmp_path / "m").exists()
    assert train_cli.main(["--env-options", '{"reward_split": "nope"}', "--out", str(tmp_path / "v"), "--quiet"]) == 2
    assert "reward_split" in capsys.readouterr().err
    assert train_cli.main(["--resume", "--out", str(tmp_path / "none")]) == 2
    assert "error: --resume: no " in capsys.readouterr().err
    assert train_cli.main(["--timesteps", "0", "--out", str(tmp_path / "z"), "--quiet"]) == 2
    for flag, value in (("--seed", "-1"), ("--eval-seeds", "1,-2")):
        out = tmp_path / f"seed{flag}"
        assert train_cli.main([flag, value, "--out", str(out), "--quiet"]) == 2
        assert f"{flag.lstrip('-').replace('-', '_')}: got -" in capsys.readouterr().err
        assert not out.exists()  # refused before the run folder was made (numpy used to fail only later)


@pytest.mark.slow
def test_the_documented_longer_run_beats_random_and_no_control(tmp_path):
    """docs/rl.md's 'longer run' (about 3-5 min on 2 cores): BC on 4 SwarmControl episodes + 20k PPO timesteps."""
    rc = train_cli.main(["--scenario", "toy", "--timesteps", "20000", "--seed", "0", "--bc-episodes", "4",
                         "--eval-every", "5000", "--out", str(tmp_path / "run"), "--quiet"])
    assert rc == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    res = {k: v["mean_return"] for k, v in summary["results"].items()}
    assert res["rl"] > res["random"] + 500.0 and res["rl"] > res["no_control"]
    evals = [json.loads(line) for line in (tmp_path / "run" / "eval.jsonl").read_text().splitlines()]
    assert [e["timesteps"] for e in evals] == [0, 5000, 10000, 15000, 20000]


def test_another_sb3_algorithm_by_name_trains_clones_and_checkpoints_its_replay_buffer(tmp_path):
    out = tmp_path / "sac"
    config = TrainConfig(env=EnvSpec("toy", max_periods=8, message_size=32), algo="sac", timesteps=200, num_envs=1,
                         out=str(out), eval_seeds=(0,), eval_schemes=("random",), bc_episodes=1, bc_epochs=5,
                         checkpoint_every=100, algo_kwargs={"learning_starts": 40, "buffer_size": 1000,
                                                            "batch_size": 32})
    result = train(config, progress=False)
    assert result.timesteps == 200 and result.bc["value_first_loss"] is None  # SAC: the actor only
    assert result.bc["final_loss"] < result.bc["first_loss"]
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == [
        "model_100.replay.pkl", "model_100.zip", "model_200.replay.pkl", "model_200.zip"]
    from controllers.rl_policy import load_meta

    assert load_meta(out / "model.zip").algo == "SAC"
    assert np.isfinite(result.results["rl"]["mean_return"])
