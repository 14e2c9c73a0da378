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


@pytest.mark.parametrize(("argv", "line"), [
    (["--cpus", "one"], "argument --cpus: got 'one'; allowed: comma-separated integers >= 1"),
    (["--cpus", "1,0"], "argument --cpus: got '1,0'; allowed: comma-separated integers >= 1"),
    (["--num-envs", "0"], "argument --num-envs: got '0'; allowed: an integer >= 1"),
    (["--sample-steps", "0"], "argument --sample-steps: got '0'; allowed: an integer >= 1"),
    (["--learn-timesteps", "-5"], "argument --learn-timesteps: got '-5'; allowed: an integer >= 1"),
    (["--torch-threads", "0"], "argument --torch-threads: got '0'; allowed: an integer >= 1"),
])
def test_bad_inputs_are_one_line_usage_errors(capsys, monkeypatch, argv, line):
    monkeypatch.setattr(benchmark, "measure", lambda *a, **k: pytest.fail("the benchmark ran"))
    with pytest.raises(SystemExit) as exc:
        benchmark.main(argv)
    assert exc.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == f"python -m experiments.rl.benchmark: error: {line}"
