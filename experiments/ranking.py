"""Each scheme ranked per scenario on four metrics, with its gap to the true-world reference and its
paired difference to SwarmControl by seed (issue 17's report that decides).

The metrics, each computed per run from its summary (the mean over the report window):

* Σ ln(r/1 kbit/s) with every session rate floored at `reference_gap.RATE_FLOOR_BPS`;
* the minimum session rate; Jain's index of the session rates; the sum throughput.

Where the scenario is in the FDM world the true-world reference (`reference_gap.references`) is known
per seed, and a scheme's gap to it is taken seed by seed: δ = exp((U_ref − U)/S) − 1 for Σ ln r
(MATH.md §3.5), 1 − x/x_ref for the two rates (the reference's minimum session is that of its
Σ ln r optimum, its sum the best sum throughput); Jain's index has no reference (no search maximizes
it). The paired difference SC − scheme is taken on the seeds both ran; every interval is
`stats.bootstrap_ci`'s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from experiments.reference_gap import RATE_FLOOR_BPS, floored_log_rate, shortfall
from experiments.stats import NA_MARK, UNBOUNDED, Estimate, bootstrap_ci

SEPARATION = 0.10  # the paired difference a comparison must resolve: 10 % (see `separation_margin`)
KBPS = 1e3


@dataclass(frozen=True)
class Metric:
    """One ranking metric: how a run's summary gives it, its units and the reference's field."""

    key: str
    label: str
    unit: str  # "kbit/s" or "" (Σ ln r and Jain's index have no unit)
    scale: float  # displayed in units of this
    digits: int
    domain: tuple[float, float]
    reference_key: str | None  # its field in a references.json entry; None: no reference

    def format(self, est: Estimate) -> str:
        return est.format(self.scale, self.digits)

    def number(self, value: float) -> str:
        return f"{round(value / self.scale, self.digits) + 0.0:.{self.digits}f}" if math.isfinite(value) else NA_MARK


LOG_RATE = Metric("log_rate", "Σ ln(r/1 kbit/s)", "", 1.0, 2, UNBOUNDED, "utility")
MIN_SESSION = Metric("min_session", "minimum session rate (kbit/s)", "kbit/s", KBPS, 1, (0.0, math.inf),
                     "min_session_bps")
JAIN = Metric("jain", "Jain's index", "", 1.0, 3, (0.0, 1.0), None)
SUM = Metric("sum", "sum throughput (kbit/s)", "kbit/s", KBPS, 1, (0.0, math.inf), "sum_bps")
METRICS = (LOG_RATE, MIN_SESSION, JAIN, SUM)


def session_rates(summary: dict[str, Any]) -> list[float] | None:
    """The run's per-session rates over the window; None where the summary lacks some (> 8 sessions)."""
    sessions = int(summary.get("num_sessions") or 0)
    rates = [summary.get(f"session{j}_throughput_bps") for j in range(sessions)]
    if not sessions or any(r is None for r in rates):
        return None
    return [float(r) for r in rates]


def metric_value(metric: Metric, summary: dict[str, Any]) -> float:
    """The run's value of ``metric``; NaN where it is undefined (e.g. Jain's index when every session starved)."""
    if metric.key == LOG_RATE.key:
        rates = session_rates(summary)
        return math.nan if rates is None else floored_log_rate(rates)
    column = {MIN_SESSION.key: "min_session_throughput_bps", JAIN.key: "jain_fairness",
              SUM.key: "throughput_bps"}[metric.key]
    value = summary.get(column)
    return math.nan if value is None else float(value)


def seed_values(groups: dict[tuple, list], scenario: str, controllers: Sequence[str],
                metric: Metric) -> dict[str, dict[int, float]]:
    """scheme -> {seed: value} over the finished runs of ``scenario``."""
    return {c: {int(s["seed"]): metric_value(metric, s) for s in groups.get((scenario, c), [])} for c in controllers}


def sessions_of(groups: dict[tuple, list], scenario: str) -> int:
    """The scenario's session count, from any of its runs (2, the paper's, when none says)."""
    for (name, _), summaries in groups.items():
        if name == scenario:
            for s in summaries:
                if s.get("num_sessions"):
                    return int(s["num_sessions"])
    return 2


def reference_values(refs: dict[str, dict[str, Any]], scenario: str, metric: Metric) -> dict[int, float]:
    """{seed: the reference's value of ``metric``} for the seeds of ``scenario`` in ``refs``."""
    if metric.reference_key is None:
        return {}
    out = {}
    for key, entry in refs.items():
        name, _, seed = key.rpartition("/")
        if name == scenario and metric.reference_key in entry:
            value = entry[metric.reference_key]
            out[int(seed)] = math.nan if value is None else float(value)
    return out


def gap(metric: Metric, reference: float, value: float, sessions: int) -> float:
    """A run's gap to its seed's reference: δ for Σ ln r, the shortfall 1 − x/x_ref for a rate (NaN
    where the reference is not > 0)."""
    if metric.key == LOG_RATE.key:
        return shortfall(reference, value, sessions)
    if not (math.isfinite(reference) and reference > 0 and math.isfinite(value)):
        return math.nan
    return 1.0 - value / reference


def separation_margin(metric: Metric, sessions: int, reference_mean: float | None, means: Sequence[float]) -> float:
    """The paired difference a comparison must resolve: a relative `SEPARATION` (10 %).

    For a rate it is 10 % of the reference's mean over the seeds, or, where there is no reference, of
    the larger of the two schemes' means. For Σ ln r a relative difference is a difference of logs: 10 %
    more in every session's rate is S·ln 1.1 (a 10 % geometric-mean rate difference, δ = 10 %); 10 %
    of U_ref itself would depend on the rate unit and turn negative for rates under 1 kbit/s.
    """
    if metric.key == LOG_RATE.key:
        return sessions * math.log1p(SEPARATION)
    if reference_mean is not None and math.isfinite(reference_mean) and reference_mean > 0:
        return SEPARATION * reference_mean
    finite = [m for m in means if math.isfinite(m)]
    return SEPARATION * max(finite) if finite else math.nan


@dataclass(frozen=True)
class Paired:
    """SC − ``scheme`` on each seed both ran: their mean and interval, and the differences' SD."""

    scheme: str
    seeds: tuple[int, ...]
    differences: tuple[float, ...]
    estimate: Estimate
    sd: float  # sample standard deviation (n − 1); NaN for fewer than 2 seeds

    def format(self, metric: Metric) -> str:
        """'mean [low, high] (n seeds)' in the metric's units."""
        return f"{self.estimate.format(metric.scale, metric.digits)} ({seeds_text(len(self.seeds))})"


def paired(values: dict[str, dict[int, float]], scheme: str, reference_scheme: str) -> Paired | None:
    """``reference_scheme`` − ``scheme`` seed by seed (finite values only); None where they share no seed."""
    mine, theirs = values.get(reference_scheme, {}), values.get(scheme, {})
    seeds = tuple(s for s in sorted(set(mine) & set(theirs))
                  if math.isfinite(mine[s]) and math.isfinite(theirs[s]))
    if not seeds:
        return None
    diffs = tuple(mine[s] - theirs[s] for s in seeds)
    sd = float(np.std(diffs, ddof=1)) if len(diffs) >= 2 else math.nan
    return Paired(scheme, seeds, diffs, bootstrap_ci(diffs), sd)


@dataclass(frozen=True)
class Ranked:
    """One scheme's line in a scenario's ranking on one metric."""

    rank: int
    scheme: str
    estimate: Estimate
    reference: float | None  # the reference's mean over the scheme's seeds; None: no reference
    gap: Estimate | None
    paired: Paired | None  # None for SwarmControl itself or without a shared seed


def rank(metric: Metric, scenario: str, controllers: Sequence[str], groups: dict[tuple, list],
         refs: dict[str, dict[str, Any]], reference_scheme: str) -> list[Ranked]:
    """The schemes that ran on ``scenario``, best mean first; equal displayed means share a rank."""
    values = seed_values(groups, scenario, controllers, metric)
    ref = reference_values(refs, scenario, metric)
    sessions = sessions_of(groups, scenario)
    lines = []
    for c in controllers:
        if not values[c]:
            continue
        est = bootstrap_ci(list(values[c].values()), metric.domain)
        seeds = [s for s in values[c] if s in ref]
        reference = float(np.mean([ref[s] for s in seeds])) if seeds else None
        gaps = bootstrap_ci([gap(metric, ref[s], values[c][s], sessions) for s in seeds],
                            (-1.0, math.inf) if metric.key == LOG_RATE.key else (-math.inf, 1.0)) if seeds else None
        pair = None if c == reference_scheme else paired(values, c, reference_scheme)
        lines.append((est, c, reference, gaps, pair))
    lines.sort(key=lambda item: -item[0].mean if math.isfinite(item[0].mean) else math.inf)
    out: list[Ranked] = []
    for i, (est, c, reference, gaps, pair) in enumerate(lines):
        shown = metric.number(est.mean)
        same = out and metric.number(out[-1].estimate.mean) == shown and shown != NA_MARK
        out.append(Ranked(out[-1].rank if same else i + 1, c, est, reference, gaps, pair))
    return out


def seeds_text(n: int) -> str:
    return f"{n} seed{'' if n == 1 else 's'}"


def _gap_text(metric: Metric, est: Estimate | None) -> str:
    if metric.reference_key is None:
        return "— (no reference)"
    if est is None:
        return "—"
    if est.n == 0 or not math.isfinite(est.mean):
        return "n/a (the reference starves a session)" if metric.key == LOG_RATE.key else NA_MARK
    text = f"{_percent(est.mean)} %"
    if est.n >= 2 and math.isfinite(est.low) and math.isfinite(est.high):
        text += f" [{_percent(est.low)}, {_percent(est.high)}]"
    return text


def _percent(fraction: float) -> str:
    """A fraction in percent: whole numbers, or two significant digits past 10⁴ % (a starved session's δ)."""
    value = 100 * fraction
    return f"{round(value) + 0:.0f}" if abs(value) < 1e4 else f"{value:.1e}"  # + 0: no "-0"


def ranking_rows(scenario: str, controllers: Sequence[str], groups: dict[tuple, list],
                 refs: dict[str, dict[str, Any]], reference_scheme: str) -> list[list[str]]:
    """The ranking table of one scenario: per metric, its schemes best first."""
    rows = []
    for metric in METRICS:
        for line in rank(metric, scenario, controllers, groups, refs, reference_scheme):
            pair = ("—" if line.paired is None else
                    line.paired.format(metric))
            rows.append([metric.label, str(line.rank), line.scheme, metric.format(line.estimate),
                         "—" if line.reference is None else metric.number(line.reference),
                         _gap_text(metric, line.gap), pair])
    return rows


HEADER = ["metric", "rank", "scheme", "mean [95 % CI]", "reference (mean over seeds)", "gap to the reference [CI]",
          "SC − scheme, paired by seed [CI]"]


def explanation(motion: bool, any_reference: bool) -> list[str]:
    """What the ranking tables' columns mean."""
    lines = [f"Per run: Σ ln(r/1 kbit/s) of the session rates over the window, each floored at "
             f"{RATE_FLOOR_BPS:.0f} bit/s (a starved session costs ln 0.001 = −6.9, so means and intervals exist); "
             "the minimum session rate; Jain's index of the session rates (n/a when every session starved); the sum "
             "throughput. Schemes are ranked by their mean (equal shown means share a rank). SC − scheme is taken seed "
             "by seed on the seeds both ran (positive: SwarmControl ahead)."]
    if any_reference:
        flown = ("with the free relays allowed to fly first (the better of holding and flying)" if motion
                 else "holding every node where it starts")
        lines.append("Reference (FDM scenarios): the true-world search of `decomposition.reference.true_world` on "
                     f"the same seed, {flown}. Gap per seed, then its mean [CI]: δ = exp((U_ref − U)/S) − 1 for "
                     "Σ ln r (MATH.md §3.5); 1 − x/x_ref for the rates, where the reference's minimum session is "
                     "that of its Σ ln r optimum (a scheme can exceed it) and its sum the best sum throughput (a "
                     "different configuration); Jain's index has no reference. Scenarios outside the FDM world have "
                     "no reference (—).")
    return [" ".join(lines), ""]
