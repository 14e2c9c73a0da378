"""``python -m pps_bridge.benchmark`` and ``python -m pps_bridge.sensitivity``: bad values stop the parse
with one line naming the flag and what it allows (exit 2), before any emulator or simulation starts."""

from __future__ import annotations

import pytest

from pps_bridge import benchmark, sensitivity


def _usage_error(capsys, main, argv) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err.splitlines()[-1]


@pytest.mark.parametrize(("argv", "line"), [
    (["--drones", "0"], "argument --drones: got '0'; allowed: an integer in [1, 255] (one MAVLink system id each)"),
    (["--drones", "256"], "argument --drones: got '256'; allowed: an integer in [1, 255] (one MAVLink system id "
                          "each)"),
    (["--seconds", "0.5"], "argument --seconds: got '0.5'; allowed: a finite number >= 1 (s)"),
    (["--telemetry-hz", "0"], "argument --telemetry-hz: got '0'; allowed: a finite number > 0 (Hz)"),
    (["--stream-hz", "2"], "argument --stream-hz: got '2'; allowed: a finite number > 2 (Hz; PX4 leaves offboard "
                           "below 2 Hz)"),
    (["--lockstep-steps", "-1"], "argument --lockstep-steps: got '-1'; allowed: an integer >= 0 (0: skip)"),
])
def test_benchmark_bad_inputs(capsys, monkeypatch, argv, line):
    monkeypatch.setattr(benchmark, "run", lambda *a, **k: pytest.fail("the benchmark ran"))
    assert _usage_error(capsys, benchmark.main, argv) == f"python -m pps_bridge.benchmark: error: {line}"


@pytest.mark.parametrize(("argv", "line"), [
    (["--sigmas", "1e-3", "-1"], "argument --sigmas: got '-1'; allowed: a finite number >= 0 (m)"),
    (["--sigmas", "nan"], "argument --sigmas: got 'nan'; allowed: a finite number >= 0 (m)"),
    (["--draws", "0"], "argument --draws: got '0'; allowed: an integer >= 1"),
    (["--periods", "0"], "argument --periods: got '0'; allowed: an integer >= 1"),
    (["--seed", "-1"], "argument --seed: got '-1'; allowed: an integer >= 0 (random seeds are non-negative)"),
])
def test_sensitivity_bad_inputs(capsys, monkeypatch, argv, line):
    monkeypatch.setattr(sensitivity, "sensitivity", lambda *a, **k: pytest.fail("the study ran"))
    assert _usage_error(capsys, sensitivity.main, argv) == f"python -m pps_bridge.sensitivity: error: {line}"
