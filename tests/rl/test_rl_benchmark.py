"""The learner benchmark: in-process vs 2 SuperSuit workers, printed side by side."""

from __future__ import annotations

import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")
pytest.importorskip("supersuit")

from experiments.rl import benchmark
from experiments.rl.envs import EnvSpec


def test_both_worker_settings_are_measured_and_printed(capsys):
    spec = EnvSpec(scenario="toy", max_periods=8, message_size=8)
    rows = [benchmark.measure(spec, c, num_envs=2, sample_steps=10, learn_timesteps=640) for c in (1, 2)]
    assert [r.num_cpus for r in rows] == [1, 2]
    for r in rows:
        assert r.agents == 5 and r.sample_env_steps_per_s > 0 and r.learn_env_steps_per_s > 0
        assert r.learn_agent_steps_per_s == pytest.approx(5 * r.learn_env_steps_per_s)
    table = benchmark.format_rows(rows)
    assert "in-proc" in table.splitlines()[1] and table.splitlines()[2].split()[0] == "2"


def test_bad_cpus_are_named(capsys):
    assert benchmark.main(["--cpus", "one"]) == 2
    assert "--cpus" in capsys.readouterr().err
