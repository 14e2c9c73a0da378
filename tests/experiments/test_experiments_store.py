"""Atomic writes, the tidy tables, Parquet when pyarrow is there, and a clear message without Ray."""

from __future__ import annotations

import csv
import sys

import pytest

from experiments.engines import run_specs
from experiments.episode import execute
from experiments.spec import RunSpec, UsageError
from experiments.store import ResultStore, atomic_write_text


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path, monkeypatch):
    path = tmp_path / "table.csv"
    atomic_write_text(path, "old\n")

    def broken_fsync(fd):
        raise OSError("disk full")

    monkeypatch.setattr("swarm_env.files.os.fsync", broken_fsync)  # the helper store re-exports
    with pytest.raises(OSError, match="disk full"):
        atomic_write_text(path, "new\n")
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["table.csv"]  # no temporary file left behind


def _records(tmp_path):
    specs = [RunSpec(study="t", scenario="toy", controller=c, seed=0, periods=3, window=2)
             for c in ("no_control", "best_response")]
    store = ResultStore(tmp_path)
    run_specs(specs, store, execute, workers=1, progress=False)
    return store, store.load_runs(specs)


def test_tables_have_a_row_per_run_and_per_step(tmp_path):
    store, records = _records(tmp_path)
    written = store.write_tables(records)
    assert tmp_path / "runs.csv" in written and tmp_path / "steps.csv" in written
    with open(tmp_path / "runs.csv", newline="") as handle:
        runs = list(csv.DictReader(handle))
    with open(tmp_path / "steps.csv", newline="") as handle:
        steps = list(csv.DictReader(handle))
    assert [r["controller"] for r in runs] == ["no_control", "best_response"]
    assert len(steps) == 6 and {s["step"] for s in steps} == {"1", "2", "3"}
    assert {"scenario", "controller", "seed", "params_hash", "throughput_bps", "periods"} <= set(runs[0])


def test_parquet_matches_csv(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    store, records = _records(tmp_path)
    store.write_tables(records)
    table = pq.read_table(tmp_path / "runs.parquet").to_pylist()
    assert [r["throughput_bps"] for r in table] == [r["summary"]["throughput_bps"] for r in records]
    assert pq.read_table(tmp_path / "steps.parquet").num_rows == 6


def test_ray_engine_without_ray_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    spec = RunSpec(study="t", scenario="toy", controller="no_control", seed=0, periods=1, window=1)
    with pytest.raises(UsageError, match=r"\[ray\]"):
        run_specs([spec, spec], ResultStore(tmp_path), execute, engine="ray", progress=False)
