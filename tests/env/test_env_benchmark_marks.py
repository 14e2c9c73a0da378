"""Benchmarks mark a figure that misses its target with MISSED (formatting only, no timings)."""

from __future__ import annotations

import math

import pytest

from swarm_env import benchmark
from swarm_env.benchmarking import MISSED, misses_target, target_mark, with_target


def test_lower_is_better_targets_are_strict_and_higher_is_better_ones_inclusive():
    assert not misses_target(19.9, 20.0) and misses_target(20.0, 20.0) and misses_target(25.7, 20.0)
    assert not misses_target(30.0, 30.0, "higher") and misses_target(29.9, 30.0, "higher")
    assert misses_target(math.nan, 20.0) and misses_target(math.nan, 30.0, "higher")  # no figure misses
    assert not misses_target(1e9, None)  # no target
    with pytest.raises(ValueError, match="better"):
        misses_target(1.0, 2.0, "smaller")


def test_the_mark_is_printed_beside_the_figure_only_when_missed():
    assert target_mark(25.7, 20.0) == MISSED and target_mark(12.0, 20.0) == ""
    assert with_target("radio 25.70 ms", 25.7, 20.0) == f"radio 25.70 ms  {MISSED}"
    assert with_target("radio 12.00 ms", 12.0, 20.0) == "radio 12.00 ms"


def test_the_env_benchmark_marks_a_slow_radio_update_and_a_slow_pybullet_swarm():
    # the case: the 10-obstacle radio update took 25.7 ms against < 20 ms
    assert benchmark.format_radio_line(10, 25.7).endswith(MISSED)
    assert MISSED not in benchmark.format_radio_line(0, 12.3)
    rows = [("kinematic", 8, {"steps_per_s": 500.0, "real_time_factor": 500.0}),
            ("pybullet", 8, {"steps_per_s": 12.0, "real_time_factor": 12.0}),  # target 30x
            ("pybullet", 32, {"steps_per_s": 9.0, "real_time_factor": 9.0})]  # target 8x
    header, kinematic, slow, fast = benchmark.format_env_rows(rows)
    assert "target x" in header
    assert MISSED in slow and MISSED not in fast and MISSED not in kinematic
    assert slow.split()[:2] == ["pybullet", "8"]


@pytest.mark.parametrize(("argv", "line"), [
    (["--sizes", "8", "1"], "argument --sizes: got '1'; allowed: an integer >= 2 (drones)"),
    (["--periods", "0"], "argument --periods: got '0'; allowed: an integer >= 1"),
    (["--radio-nodes", "0"], "argument --radio-nodes: got '0'; allowed: an integer >= 1 (nodes)"),
    (["--seed", "-1"], "argument --seed: got '-1'; allowed: an integer >= 0 (random seeds are non-negative)"),
])
def test_bad_inputs_are_one_line_usage_errors(capsys, monkeypatch, argv, line):
    monkeypatch.setattr(benchmark, "time_env", lambda *a, **k: pytest.fail("the benchmark ran"))
    with pytest.raises(SystemExit) as exc:
        benchmark.main(argv)
    assert exc.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == f"python -m swarm_env.benchmark: error: {line}"
