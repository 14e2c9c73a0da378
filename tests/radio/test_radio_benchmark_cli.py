"""``python -m swarm_env.radio.benchmark``: bad sizes and counts stop the parse with one line (exit 2)."""

from __future__ import annotations

import pytest

from swarm_env.radio import benchmark


@pytest.mark.parametrize(("argv", "line"), [
    (["-5"], "argument num_nodes: got '-5'; allowed: an integer >= 1 (nodes)"),
    (["100", "zero"], "argument num_nodes: got 'zero'; allowed: an integer >= 1 (nodes)"),
    (["--repeats", "0"], "argument --repeats: got '0'; allowed: an integer >= 1"),
    (["--obstacles", "-1"], "argument --obstacles: got '-1'; allowed: an integer >= 0"),
    (["--moving-obstacle-repeats", "0"], "argument --moving-obstacle-repeats: got '0'; allowed: an integer >= 1"),
])
def test_bad_inputs_are_one_line_usage_errors(capsys, monkeypatch, argv, line):
    monkeypatch.setattr(benchmark, "time_radio_update", lambda *a, **k: pytest.fail("the benchmark ran"))
    with pytest.raises(SystemExit) as exc:
        benchmark.main(argv)
    assert exc.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == f"python -m swarm_env.radio.benchmark: error: {line}"
