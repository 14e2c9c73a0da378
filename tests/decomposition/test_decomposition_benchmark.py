"""The end-to-end benchmark runs on s3 with a few iterations and prints every table row and column."""

from __future__ import annotations

import pytest

from decomposition import benchmark
from swarm_env.benchmarking import MISSED


def test_benchmark_prints_the_tables_on_the_smallest_case(capsys):
    text = benchmark.main(["--sizes", "8", "--iterations", "5", "20", "--max-seconds", "60"])
    assert capsys.readouterr().out.strip() == text.strip()
    lines = text.splitlines()
    timing = next(i for i, line in enumerate(lines) if "ready cold" in line)
    for column in ("nodes", "links", "sess", "ready warm", "paper", "target", "met c/w", "node solve med",
                   "iteration med", "node solves/it", "batch it med", "iters"):
        assert column in lines[timing]
    row = lines[timing + 2].split()
    assert row[:4] == ["s3", "8", "5", "2"] and row[-1] == "20"
    assert "< 3 s" in lines[timing + 2] and "< 0.1 s" in lines[timing + 2]
    gap = next(i for i, line in enumerate(lines) if "U delivered" in line)
    for column in ("iters", "U nominal", "violation", "U_ub", "δ (upper)", "δ (lower)", "goal", "met"):
        assert column in lines[gap]
    rows = lines[gap + 2: gap + 4]
    assert [r.split()[:2] for r in rows] == [["s3", "5"], ["s3", "20"]]
    assert all("≤ " in r and "≥ " in r and "n/a" not in r for r in rows)  # a measured, bracketed gap
    assert any(line.startswith("δ (upper) stays <= 1 % from iteration: s3 ") for line in lines)
    # the certified bracket brackets the SCALE/SLSQP value of s3 (19.18444, test_decomposition_solvers_log_rate)
    ref = next(line for line in lines if line.strip().startswith("s3: U_lb = "))
    lower, upper = float(ref.split()[3]), float(ref.split()[9])
    assert lower <= 19.18445 + 1e-4 and upper >= 19.18444 - 1e-4 and upper - lower < 1e-3


def test_a_budget_too_small_for_the_checkpoints_prints_na(monkeypatch):
    monkeypatch.setattr(benchmark, "BUDGET_MARGIN", 1e-9)  # no iteration fits after the probe
    text = benchmark.main(["--sizes", "8", "--iterations", "5", "--max-seconds", "60"])
    assert "n/a (budget)" in text and "batch run cut by the budget" in text


def test_a_run_cut_by_the_budget_reports_its_last_iteration(monkeypatch):
    # the budget allows 7 iterations whatever the machine's load (the wall-clock budget is tested alone)
    monkeypatch.setattr(benchmark, "iterations_that_fit", lambda left_s, per_iteration_s, want: min(want, 7))
    text = benchmark.main(["--sizes", "8", "--iterations", "5", "1000000", "--max-seconds", "60"])
    run = int(next(line for line in text.splitlines() if line.split()[:1] == ["s3"]).split()[-1])
    assert run == 7
    gap_rows = [line.split() for line in text.splitlines() if line.split()[:2] == ["s3", str(run)]]
    assert gap_rows and "%" in gap_rows[0]
    assert "n/a (budget)" in text and f"-> {run} of 1000000 iterations" in text


def test_the_budget_fits_what_its_margin_of_the_time_left_allows(monkeypatch):
    monkeypatch.setattr(benchmark, "BUDGET_MARGIN", 0.9)
    assert benchmark.iterations_that_fit(10.0, 0.5, 100) == 18
    assert benchmark.iterations_that_fit(10.0, 0.01, 100) == 100  # all wanted fit
    assert benchmark.iterations_that_fit(-2.0, 0.5, 100) < 1  # compile and probes used the budget up
    assert benchmark.iterations_that_fit(10.0, 0.0, 100) == 100


def _size(cold_s: float, warm_s: float) -> benchmark.SizeResult:
    ref = benchmark.Reference(None, None, "no reference (test)", 0.0)
    return benchmark.SizeResult("s3", 8, 5, 2, cold_s, warm_s, ref)


@pytest.mark.parametrize("cold_s, warm_s, met", [(0.05, 0.02, "yes/yes"), (0.25, 0.02, f"{MISSED}/yes"),
                                                 (0.25, 0.1, f"{MISSED}/{MISSED}")])
def test_ready_times_over_their_target_are_marked_missed(cold_s, warm_s, met):
    assert benchmark.READY_TARGET_S[8] == 0.1
    text = benchmark.report([_size(cold_s, warm_s)], [5], seed=0)
    row = next(line for line in text.splitlines() if line.split()[:2] == ["s3", "8"])
    assert row.split("|")[1].split()[-1] == met


@pytest.mark.parametrize(("argv", "line"), [
    (["--sizes", "0"], "argument --sizes: got '0'; allowed: an integer >= 2 (drones; 8 is s3)"),
    (["--iterations", "5", "0"], "argument --iterations: got '0'; allowed: an integer >= 1"),
    (["--seed", "-1"], "argument --seed: got '-1'; allowed: an integer >= 0 (random seeds are non-negative)"),
    (["--max-seconds", "0"], "argument --max-seconds: got '0'; allowed: a finite number > 0 (s)"),
    (["--max-seconds", "inf"], "argument --max-seconds: got 'inf'; allowed: a finite number > 0 (s)"),
    (["--control-range-db", "nan"], "argument --control-range-db: got 'nan'; allowed: a finite number (dB)"),
])
def test_bad_inputs_are_one_line_usage_errors(capsys, monkeypatch, argv, line):
    monkeypatch.setattr(benchmark, "bench_size", lambda *a, **k: pytest.fail("the benchmark ran"))
    with pytest.raises(SystemExit) as exc:
        benchmark.main(argv)
    assert exc.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == f"python -m decomposition.benchmark: error: {line}"
