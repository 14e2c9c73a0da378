"""The benchmark harness reports consistent numbers (no wall-clock thresholds here)."""

from __future__ import annotations

import pytest

from swarm_env.flight import FLIGHT_BACKENDS
from swarm_env.flight.benchmark import benchmark_scenario, time_flight


@pytest.mark.parametrize("backend", FLIGHT_BACKENDS)
def test_time_flight_reports_steps_and_real_time_factor(backend: str) -> None:
    r = time_flight(backend, 4, sim_seconds=1.0, seed=1)
    assert r["backend"] == backend and r["num_drones"] == 4
    assert r["sim_seconds"] == pytest.approx(1.0)
    assert r["physics_steps"] == 240
    assert r["steps_per_s"] == pytest.approx(r["physics_steps"] / r["wall_s"])
    assert r["real_time_factor"] == pytest.approx(r["sim_seconds"] / r["wall_s"])
    assert r["drone_steps_per_s"] == pytest.approx(4 * r["steps_per_s"])
    assert r["cpu_real_time_factor"] > 0


def test_benchmark_scenario_mixes_hold_and_moving_drones() -> None:
    config, home = benchmark_scenario(8)
    assert home.shape == (8, 3)
    assert 0 < config.hold.sum() < 8
    assert ((home >= config.bounds_min_m) & (home <= config.bounds_max_m)).all()


@pytest.mark.parametrize(("argv", "line"), [
    (["--repeats", "0"], "argument --repeats: got '0'; allowed: an integer >= 1"),
    (["--drones", "8", "-1"], "argument --drones: got '-1'; allowed: an integer >= 1 (drones)"),
    (["--sim-seconds", "0"], "argument --sim-seconds: got '0'; allowed: a finite number > 0 (simulated s)"),
    (["--sim-seconds", "nan"], "argument --sim-seconds: got 'nan'; allowed: a finite number > 0 (simulated s)"),
    (["--seed", "-1"], "argument --seed: got '-1'; allowed: an integer >= 0 (random seeds are non-negative)"),
])
def test_bad_inputs_are_one_line_usage_errors(capsys, monkeypatch, argv, line) -> None:
    from swarm_env.flight import benchmark

    monkeypatch.setattr(benchmark, "time_flight", lambda *a, **k: pytest.fail("the benchmark ran"))
    with pytest.raises(SystemExit) as exc:
        benchmark.main(argv)
    assert exc.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == f"python -m swarm_env.flight.benchmark: error: {line}"
