"""REPORT.md: a header saying what ran and how, the study's sections, and the list of produced files."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.stats import (
    FAILED_MARK,
    NA_MARK,
    NEVER_SETTLES_MARK,
    UNBOUNDED,
    Estimate,
    bootstrap_ci,
)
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


NONNEGATIVE = (0.0, math.inf)
# the range of each summary column (`experiments.metrics.summarize_trace`): the intervals stay inside it
COLUMN_DOMAINS: dict[str, tuple[float, float]] = {
    "throughput_bps": NONNEGATIVE, "throughput_std_bps": NONNEGATIVE, "min_session_throughput_bps": NONNEGATIVE,
    "jain_fairness": (0.0, 1.0), "tx_power_total_w": NONNEGATIVE, "settle_s": NONNEGATIVE,
    "act_s_per_step": NONNEGATIVE, "act_s_per_node_step": NONNEGATIVE, "env_step_s": NONNEGATIVE,
    "setup_s": NONNEGATIVE, "policy_failures": NONNEGATIVE, "objective_value": UNBOUNDED,
}
MARK_MEANINGS = {
    FAILED_MARK: "no run of the cell finished (each raised: see Failed runs)",
    NEVER_SETTLES_MARK: "the run's throughput never stayed within ±10 % of its final-window mean",
    NA_MARK: "undefined for another reason (e.g. the fairness of sessions that all got nothing)",
}


def column_domain(column: str) -> tuple[float, float]:
    """The range a summary column's values (and so its interval) lie in; unbounded when unknown."""
    if column.startswith("session") and column.endswith("_throughput_bps"):
        return NONNEGATIVE
    return COLUMN_DOMAINS.get(column, UNBOUNDED)


def estimate(summaries: Sequence[dict[str, Any]], column: str, runs: int | None = None) -> Estimate:
    """The column's mean and bootstrap interval over the runs' summaries, within the column's domain.
    ``runs``: how many runs the cell was meant to have (those missing from ``summaries`` failed)."""
    est = bootstrap_ci([s.get(column) for s in summaries], column_domain(column))
    return est.with_failed(runs - len(summaries)) if runs is not None else est


def marks_legend(text: str) -> list[str]:
    """One line per table mark that ``text`` uses, saying what the mark means."""
    return [f"`{mark}`: {meaning}" for mark, meaning in MARK_MEANINGS.items() if mark in text]


def mean_steps(records: Sequence[dict[str, Any]], column: str) -> tuple[np.ndarray, np.ndarray]:
    """(time_s, mean over runs) of a per-step column, over the steps every run has."""
    if not records:
        return np.zeros(0), np.zeros(0)
    length = min(len(r["steps"]) for r in records)
    t = np.array([row["time_s"] for row in records[0]["steps"][:length]])
    values = np.array([[row[column] for row in r["steps"][:length]] for r in records], dtype=float)
    return t, values.mean(axis=0)


def fmt(value: float | None, digits: int = 1, scale: float = 1.0, undefined: str = NA_MARK) -> str:
    """One number for a table, or the ``undefined`` mark (e.g. `FAILED_MARK`) when there is none."""
    if value is None or not np.isfinite(value):
        return undefined
    return f"{round(value / scale, digits) + 0.0:.{digits}f}"  # + 0.0: no "-0"


def pct(value: float | None, digits: int = 0) -> str:
    """A percentage for a table: '52 %', or 'n/a' when undefined."""
    text = fmt(value, digits)
    return text if text == NA_MARK else f"{text} %"


def write_report(out_dir: Path, title: str, command: Sequence[str], protocol: Sequence[str], body: str,
                 files: Sequence[Path], errors: dict[str, str], outcome_line: str) -> Path:
    """Assemble and atomically write ``out_dir/REPORT.md``."""
    lines = [f"# {title}", "",
             f"Command: `{' '.join(command)}`  ",
             f"swarmcontrol {package_version()}, git {git_revision()}  ",
             outcome_line, "", "## Protocol", ""]
    lines += [f"- {p}" for p in protocol]
    lines += ["", body.rstrip(), ""]
    legend = marks_legend(body)
    if legend:
        lines += ["Marks in the tables: " + "; ".join(legend) + ".", ""]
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
