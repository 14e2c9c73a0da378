"""Results on disk: one file per finished run, tidy tables, and a manifest — all written atomically.

Layout of an output folder::

    runs/<key>.json     one finished run (summary, per-step rows, optional detail); written when it ends
    runs.csv            one row per run      (+ runs.parquet when pyarrow is installed)
    steps.csv           one row per run-step (+ steps.parquet)
    manifest.json       what was asked for: command, runs (scenario, controller, seed, params), versions

A run file exists only once its run has finished (tmp file + ``os.replace``), so after an
interruption ``--resume`` keeps every finished run and redoes only the others.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import math
import platform
import subprocess
import sys
from collections.abc import Iterable, Sequence
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from experiments.spec import RunSpec
from swarm_env.files import atomic_write_bytes, atomic_write_text  # re-exported: plots and report use them

RUNS_DIR = "runs"


def _json_default(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "item"):
        return value.item()
    return str(value)


def _clean(value: Any) -> Any:
    """NaN/inf become None so the JSON stays standard."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    return value


@functools.lru_cache(maxsize=4)
def git_revision(root: Path | None = None) -> str:
    """The checkout's commit (with ``-dirty`` when it has changes), or 'unknown' outside git."""
    cwd = root or Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=10,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=cwd,
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
        return rev + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def package_version() -> str:
    try:
        return metadata.version("swarmcontrol")
    except metadata.PackageNotFoundError:
        return "unknown"


class ResultStore:
    """An output folder: finished runs by key, and the tables and manifest built from them."""

    def __init__(self, out_dir: str | Path) -> None:
        self.out_dir = Path(out_dir)
        self.runs_dir = self.out_dir / RUNS_DIR

    def run_path(self, key: str) -> Path:
        return self.runs_dir / f"{key}.json"

    def finished_keys(self) -> set[str]:
        if not self.runs_dir.is_dir():
            return set()
        return {p.stem for p in self.runs_dir.glob("*.json")}

    def save_run(self, record: dict[str, Any]) -> Path:
        path = self.run_path(record["summary"]["key"])
        atomic_write_text(path, json.dumps(_clean(record), default=_json_default))
        return path

    def load_run(self, key: str) -> dict[str, Any]:
        with open(self.run_path(key), encoding="utf-8") as handle:
            return json.load(handle)

    def load_runs(self, specs: Iterable[RunSpec]) -> list[dict[str, Any]]:
        """The finished records of ``specs``, in their order (unfinished ones are skipped)."""
        done = self.finished_keys()
        return [self.load_run(s.key) for s in specs if s.key in done]

    # -- tables -----------------------------------------------------------------------------------
    def write_tables(self, records: Sequence[dict[str, Any]]) -> list[Path]:
        """runs.csv and steps.csv (and .parquet with pyarrow); returns the paths written."""
        runs = [r["summary"] for r in records]
        ident = ("key", "study", "scenario", "controller", "label", "seed")
        steps = [{**{k: r["summary"][k] for k in ident}, **row} for r in records for row in r["steps"]]
        written = [self._write_table("runs", runs), self._write_table("steps", steps)]
        return [p for group in written for p in group]

    def _write_table(self, name: str, rows: list[dict[str, Any]]) -> list[Path]:
        columns: list[str] = []
        for row in rows:
            columns.extend(k for k in row if k not in columns)
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in columns})
        paths = [self.out_dir / f"{name}.csv"]
        atomic_write_text(paths[0], buffer.getvalue())
        parquet = write_parquet(self.out_dir / f"{name}.parquet", rows, columns)
        if parquet is not None:
            paths.append(parquet)
        return paths

    def write_manifest(self, specs: Sequence[RunSpec], command: Sequence[str], extra: dict[str, Any]) -> Path:
        manifest = {
            "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "command": list(command),
            "package": "swarmcontrol",
            "package_version": package_version(),
            "git_revision": git_revision(),
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            **extra,
            "runs": [{"key": s.key, "scenario": s.scenario, "controller": s.controller, "seed": s.seed,
                      "params_hash": s.params_hash, "params": s.params()} for s in specs],
        }
        path = self.out_dir / "manifest.json"
        atomic_write_text(path, json.dumps(_clean(manifest), indent=1, default=_json_default))
        return path


def write_parquet(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> Path | None:
    """Parquet beside the CSV when pyarrow is installed (None otherwise)."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    table = pa.table({c: [row.get(c) for row in rows] for c in columns})
    buffer = pa.BufferOutputStream()
    pq.write_table(table, buffer)
    atomic_write_bytes(path, buffer.getvalue().to_pybytes())
    return path
