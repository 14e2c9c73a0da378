"""``python -m decomposition.bench_compile`` parses its options: --help and bad flags stop before any timing."""

from __future__ import annotations

import pytest

from decomposition import bench_compile


@pytest.fixture
def no_benchmark(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("the benchmark ran")

    monkeypatch.setattr(bench_compile, "compile_directive", refuse)
    monkeypatch.setattr(bench_compile.NetworkState, "from_scenario", refuse)


def test_help_prints_usage_and_runs_nothing(capsys, no_benchmark):
    with pytest.raises(SystemExit) as exc:
        bench_compile.main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: python -m decomposition.bench_compile") and "--sizes" in out


@pytest.mark.parametrize(("argv", "expected"), [
    (["--bogus"], "unrecognized arguments: --bogus"),
    (["--sizes", "1", "100"], "error: argument --sizes: got '1'; allowed: an integer >= 2 (drones)\n"),
    (["--sizes", "many"], "error: argument --sizes: got 'many'; allowed: an integer >= 2 (drones)\n"),
])
def test_bad_options_are_usage_errors(capsys, no_benchmark, argv, expected):
    with pytest.raises(SystemExit) as exc:
        bench_compile.main(argv)
    assert exc.value.code == 2 and expected in capsys.readouterr().err
