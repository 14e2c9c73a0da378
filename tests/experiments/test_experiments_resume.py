"""An interrupted sweep resumes without redoing or losing finished runs."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from experiments import cli
from experiments.engines import run_specs
from experiments.episode import execute
from experiments.spec import RunSpec
from experiments.store import ResultStore

ARGS = ["compare", "--scenarios", "toy", "--controllers", "no_control", "best_response", "--seeds", "2",
        "--periods", "3", "--workers", "1", "--no-progress"]


class Interrupting:
    """The real `execute`, which raises KeyboardInterrupt (Ctrl-C) when asked for run number ``stop_at``."""

    def __init__(self, stop_at: int | None = None) -> None:
        self.stop_at = stop_at
        self.calls: list[str] = []

    def __call__(self, spec: RunSpec) -> dict:
        if self.stop_at is not None and len(self.calls) + 1 == self.stop_at:
            raise KeyboardInterrupt
        self.calls.append(spec.key)
        return execute(spec)


def test_cli_resume_after_interruption(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    first = Interrupting(stop_at=3)
    monkeypatch.setattr(cli, "execute", first)
    assert cli.main([*ARGS, "--out", str(out)]) == cli.EXIT_INTERRUPTED
    assert "--resume" in capsys.readouterr().err
    store = ResultStore(out)
    assert store.finished_keys() == set(first.calls) and len(first.calls) == 2
    before = {k: (store.run_path(k).stat().st_mtime_ns, store.run_path(k).read_bytes()) for k in first.calls}
    assert not list(store.runs_dir.glob("*.tmp"))  # no half-written run files

    second = Interrupting()
    monkeypatch.setattr(cli, "execute", second)
    assert cli.main([*ARGS, "--out", str(out), "--resume"]) == cli.EXIT_OK
    assert len(second.calls) == 2 and not set(second.calls) & set(first.calls)  # only the missing runs
    for key, (mtime, data) in before.items():  # finished runs untouched
        assert store.run_path(key).stat().st_mtime_ns == mtime and store.run_path(key).read_bytes() == data
    rows = (out / "runs.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 4  # every run in the table, the resumed ones too
    manifest = json.loads((out / "manifest.json").read_text())
    assert {r["key"] for r in manifest["runs"]} == set(first.calls) | set(second.calls)
    assert "4 runs: 2 executed, 2 already finished" in (out / "REPORT.md").read_text()

    third = Interrupting()
    monkeypatch.setattr(cli, "execute", third)
    assert cli.main([*ARGS, "--out", str(out), "--resume"]) == cli.EXIT_OK
    assert third.calls == []  # nothing left to do


def _boom(spec: RunSpec) -> dict:
    if spec.seed == 1:
        raise RuntimeError("solver exploded")
    return execute(spec)


def test_failed_run_is_reported_and_retried(tmp_path):
    specs = [RunSpec(study="t", scenario="toy", controller="no_control", seed=s, periods=2, window=1)
             for s in range(2)]
    store = ResultStore(tmp_path)
    outcome = run_specs(specs, store, _boom, workers=1, progress=False)
    assert outcome.executed == [specs[0].key] and list(outcome.errors) == [specs[1].key]
    assert "solver exploded" in outcome.errors[specs[1].key]
    assert store.finished_keys() == {specs[0].key}
    again = run_specs(specs, store, execute, workers=1, resume=True, progress=False)
    assert again.skipped == [specs[0].key] and again.executed == [specs[1].key]


def test_params_change_the_key():
    a = RunSpec(study="t", scenario="s1", controller="jotp", seed=0, periods=60)
    assert a.key == RunSpec(study="t", scenario="s1", controller="jotp", seed=0, periods=60).key
    assert a.key != RunSpec(study="t", scenario="s1", controller="jotp", seed=0, periods=61).key
    assert a.key.startswith("t__s1__jotp__seed0__")


@pytest.mark.slow
@pytest.mark.parametrize("workers", [2])
def test_process_pool_matches_serial(tmp_path, workers):
    specs = [RunSpec(study="t", scenario="toy", controller="best_response", seed=s, periods=3, window=2)
             for s in range(2)]
    pooled, serial = ResultStore(tmp_path / "pool"), ResultStore(tmp_path / "serial")
    run_specs(specs, pooled, execute, workers=workers, progress=False)
    run_specs(specs, serial, execute, workers=1, progress=False)
    for spec in specs:  # the same seeded episode wherever it runs
        assert pooled.load_run(spec.key)["summary"]["throughput_bps"] == pytest.approx(
            serial.load_run(spec.key)["summary"]["throughput_bps"])


def test_killed_process_pool_sweep_resumes(tmp_path):
    """SIGTERM to the command while two worker processes run: finished runs stay, --resume does the rest."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "experiments", "compare", "--scenarios", "s1", "--controllers", "best_response",
           "--seeds", "8", "--periods", "15", "--workers", "2", "--no-progress", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    runs = out / "runs"
    deadline = time.monotonic() + 120
    while not list(runs.glob("*.json")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == cli.EXIT_OK:
        pytest.skip("the sweep finished before the signal arrived")
    assert proc.returncode == cli.EXIT_INTERRUPTED, err
    kept = {p.name: p.read_bytes() for p in runs.glob("*.json")}
    assert 1 <= len(kept) < 8 and not list(runs.glob(".*.tmp"))
    resume = [*cmd[:cmd.index("--workers")], "--workers", "1", *cmd[cmd.index("--workers") + 2:], "--resume"]
    done = subprocess.run(resume, capture_output=True, text=True, timeout=300)
    assert done.returncode == cli.EXIT_OK, done.stderr
    assert f"8 runs: {8 - len(kept)} executed, {len(kept)} already finished" in done.stderr
    assert all((runs / name).read_bytes() == data for name, data in kept.items())
    assert len((out / "runs.csv").read_text().strip().splitlines()) == 1 + 8
