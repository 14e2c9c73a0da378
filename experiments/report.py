"""REPORT.md: a header saying what ran and how, the study's sections, and the list of produced files."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.stats import Estimate, mean_ci
from experiments.store import atomic_write_text, git_revision, package_version


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def group_summaries(records: Sequence[dict[str, Any]], by: Callable[[dict[str, Any]], tuple]) -> dict[tuple, list]:
    """Summaries grouped by ``by(summary)``, in first-seen order."""
    groups: dict[tuple, list] = defaultdict(list)
    for record in records:
        groups[by(record["summary"])].append(record["summary"])
    return dict(groups)


def estimate(summaries: Sequence[dict[str, Any]], column: str) -> Estimate:
    return mean_ci([s.get(column) if s.get(column) is not None else float("nan") for s in summaries])


def mean_steps(records: Sequence[dict[str, Any]], column: str) -> tuple[np.ndarray, np.ndarray]:
    """(time_s, mean over runs) of a per-step column, over the steps every run has."""
    if not records:
        return np.zeros(0), np.zeros(0)
    length = min(len(r["steps"]) for r in records)
    t = np.array([row["time_s"] for row in records[0]["steps"][:length]])
    values = np.array([[row[column] for row in r["steps"][:length]] for r in records], dtype=float)
    return t, values.mean(axis=0)


def fmt(value: float | None, digits: int = 1, scale: float = 1.0) -> str:
    if value is None or not np.isfinite(value):
        return "n/a"
    return f"{round(value / scale, digits) + 0.0:.{digits}f}"  # + 0.0: no "-0"


def pct(value: float | None, digits: int = 0) -> str:
    """A percentage for a table: '52 %', or 'n/a' when undefined."""
    text = fmt(value, digits)
    return text if text == "n/a" else f"{text} %"


def write_report(out_dir: Path, title: str, command: Sequence[str], protocol: Sequence[str], body: str,
                 files: Sequence[Path], errors: dict[str, str], outcome_line: str) -> Path:
    """Assemble and atomically write ``out_dir/REPORT.md``."""
    lines = [f"# {title}", "",
             f"Command: `{' '.join(command)}`  ",
             f"swarmcontrol {package_version()}, git {git_revision()}  ",
             outcome_line, "", "## Protocol", ""]
    lines += [f"- {p}" for p in protocol]
    lines += ["", body.rstrip(), ""]
    if errors:
        lines += ["## Failed runs", "",
                  "These runs raised; they are not in the tables and `--resume` retries them.", ""]
        lines += [f"- `{key}`: {message.splitlines()[0]}" for key, message in sorted(errors.items())]
        lines.append("")
    lines += ["## Files", ""]
    lines += [f"- `{p.relative_to(out_dir) if p.is_relative_to(out_dir) else p}`" for p in files]
    path = out_dir / "REPORT.md"
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path
