"""Verdicts on the paper's claims, and the seeds a paired comparison needs (issue 17's report that decides).

A claim of the paper (`experiments.paper`: SwarmControl's throughput gain over the second-best of the
schemes it was compared with, per scenario, and the abstract's mean of s5/s6) is judged on the run's
sum throughput, paired by seed. Each baseline b of the claim gets a *standing* from the interval
[lo, hi] of the paired difference SC − b (`ranking.paired`) and the margin m it must resolve
(`ranking.separation_margin`: 10 % of the reference's sum throughput, or of the larger of the two
means where there is no reference):

* ahead: lo > 0; behind: hi < 0;
* tie: the interval contains 0 and lies inside (−m, m);
* unresolved: it contains 0 and reaches past ±m (as wide as the difference it should resolve), or
  there is no interval (fewer than 2 seeds).

`decide` turns the standings into the verdict: *undecided* (with N seeds) when some baseline is
unresolved; else *reproduced* when SC is ahead of every baseline and its gain over the second best is
at least half the paper's; *partly* when it is ahead of every baseline with a smaller gain, or ahead
of some only; *not reproduced* when it is ahead of none (the reason names who ties or wins).

`seeds_needed` is the normal-approximation sample size of a paired comparison: the fewest seeds
n ≥ 3 with z·σ/√n < m, σ the measured SD of the paired differences.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any

import numpy as np

from experiments import ranking
from experiments.paper import PAPER_AVERAGE_GAIN_PERCENT, PAPER_BASELINES, PAPER_GAIN_PERCENT, paper_scenario
from experiments.reference_gap import RATE_FLOOR_BPS
from experiments.stats import CONFIDENCE, Estimate, gain_percent

MIN_SEEDS = 3
REPRODUCED, PARTLY, NOT, UNDECIDED = "reproduced", "partly", "not reproduced", "undecided"
AHEAD, BEHIND, TIE, UNRESOLVED = "ahead", "behind", "tie", "unresolved"
FLIGHT_SCENARIOS = ("s5", "s6")  # the abstract's 159 % is the mean of their gains (MATH.md §5: an inference)
CLAIM_OBJECTIVE = "max_log_rate"  # the paper's scheme comparisons ran under max-log-rate


def seeds_needed(sd: float, target: float, confidence: float = CONFIDENCE, minimum: int = MIN_SEEDS) -> int | None:
    """The fewest seeds n >= ``minimum`` whose normal-approximation half-width z·sd/√n (z the (1 + c)/2
    quantile of the standard normal: 1.96 at 95 %) lies below ``target``: n = ⌊(z·sd/target)²⌋ + 1.
    None where ``sd`` or ``target`` is undefined or ``target`` is not > 0."""
    if not (math.isfinite(sd) and math.isfinite(target)) or target <= 0 or sd < 0:
        return None
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    return max(minimum, math.floor((z * sd / target) ** 2) + 1)


def standing(est: Estimate, margin: float) -> str:
    """Where SC stands against one baseline, from the interval of SC − baseline and the margin to resolve."""
    if est.n < 2 or not (math.isfinite(est.low) and math.isfinite(est.high)):
        return UNRESOLVED
    if est.low > 0:
        return AHEAD
    if est.high < 0:
        return BEHIND
    if math.isfinite(margin) and -margin < est.low and est.high < margin:
        return TIE
    return UNRESOLVED


def decide(standings: Sequence[str], gain: float, paper_gain: float) -> str:
    """The verdict on a claim from SC's standing against each baseline and its gain (percent) over the
    second best beside the paper's (the rule of the module docstring)."""
    if not standings or UNRESOLVED in standings:
        return UNDECIDED
    ahead = sum(s == AHEAD for s in standings)
    if ahead == len(standings):
        return REPRODUCED if gain >= paper_gain / 2.0 else PARTLY
    return PARTLY if ahead else NOT


@dataclass(frozen=True)
class Comparison:
    """SC against one baseline of a claim, on the claim's metric."""

    label: str  # the baseline (with its scenario where a claim pools scenarios)
    paired: ranking.Paired
    margin: float

    @property
    def standing(self) -> str:
        return standing(self.paired.estimate, self.margin)


@dataclass(frozen=True)
class Verdict:
    claim: str  # e.g. "s1: SC +52 % over the second best of best_response, no_control"
    measured_on: str  # the registered scenarios that ran
    outcome: str
    reason: str


_STANDING_WORDS = {AHEAD: "SC ahead of", BEHIND: "SC behind", TIE: "SC ties", UNRESOLVED: "unresolved against"}


def _diff(c: Comparison, metric: ranking.Metric) -> str:
    unit = f" {metric.unit}" if metric.unit else ""
    return f"SC − {c.label} = {c.paired.estimate.format(metric.scale, metric.digits)}{unit}"


def _gain_text(gain: float) -> str:
    return "unbounded (the second best delivered nothing)" if gain == math.inf else f"{gain:.0f} %"


def judge(comparisons: Sequence[Comparison], gain: float, paper_gain: float, second_best: str,
          metric: ranking.Metric = ranking.SUM) -> tuple[str, str]:
    """(verdict, its measured reason in words and numbers)."""
    outcome = decide([c.standing for c in comparisons], gain, paper_gain)
    seeds = max((len(c.paired.seeds) for c in comparisons), default=0)
    by = {s: [c for c in comparisons if c.standing == s] for s in (AHEAD, BEHIND, TIE, UNRESOLVED)}
    unit = f" {metric.unit}" if metric.unit else ""
    gain_part = (f"its gain over the second best ({second_best}) is {_gain_text(gain)}, "
                 f"{'at least' if gain >= paper_gain / 2 else 'under'} half the paper's {paper_gain:.0f} % "
                 f"({paper_gain / 2:.0f} %)")
    if not comparisons:
        return outcome, "no baseline ran on the seeds SwarmControl ran"
    if outcome == UNDECIDED:
        parts = []
        for c in by[UNRESOLVED]:
            n = seeds_needed(c.paired.sd, c.margin)
            need = (f"about {n} seeds would separate a difference of {metric.number(c.margin)}{unit}" if n
                    else "a second seed is needed for an interval")
            parts.append(f"{_diff(c, metric)}: the interval contains 0 and reaches past "
                         f"±{metric.number(c.margin)}{unit}; {need}")
        settled = [f"{_STANDING_WORDS[c.standing]} {c.label}" for c in comparisons if c.standing != UNRESOLVED]
        rest = f" (against the others: {', '.join(settled)})" if settled else ""
        return f"{UNDECIDED} with {ranking.seeds_text(seeds)}", "; ".join(parts) + rest
    ahead = ", ".join(f"{c.label} ({_diff(c, metric)})" for c in by[AHEAD])
    if outcome == REPRODUCED:
        return outcome, f"SC is ahead of every baseline with every paired interval above 0 ({ahead}); {gain_part}"
    lagging = [f"{c.label} {'wins' if c.standing == BEHIND else 'ties'} ({_diff(c, metric)}"
               + (f", inside ±{metric.number(c.margin)}{unit})" if c.standing == TIE else ")")
               for c in by[BEHIND] + by[TIE]]
    if outcome == PARTLY and not lagging:
        return outcome, f"SC is ahead of every baseline with every paired interval above 0 ({ahead}), but {gain_part}"
    if outcome == PARTLY:
        return outcome, f"SC is ahead of {ahead} but not of every baseline: {'; '.join(lagging)}"
    return outcome, f"SC is ahead of no baseline: {'; '.join(lagging)}"


def baseline_pool(paper_sc: str | None, ran: Sequence[str], reference_scheme: str = "swarmcontrol") -> list[str]:
    """The schemes a claim compares SC with: the paper's baselines for its scenario that ran, else every
    other scheme that ran."""
    pool = [c for c in PAPER_BASELINES.get(paper_sc or "", ()) if c in ran]
    return pool or [c for c in ran if c != reference_scheme]


@dataclass(frozen=True)
class _Measured:
    """One registered scenario's side of a claim: the comparisons, the gain and who is second."""

    scenario: str
    comparisons: list[Comparison]
    others: list[Comparison]  # schemes that ran but are not the claim's baselines
    gain: float
    second_best: str | None
    seeds: int


def _measure(scenario: str, controllers: Sequence[str], groups: dict[tuple, list], refs: dict[str, dict[str, Any]],
             reference_scheme: str) -> _Measured | None:
    metric = ranking.SUM
    values = ranking.seed_values(groups, scenario, controllers, metric)
    if not values.get(reference_scheme):
        return None
    means = {c: float(np.nanmean(list(v.values()))) if v else math.nan for c, v in values.items()}
    ran = [c for c in controllers if c != reference_scheme and values[c]]
    pool = baseline_pool(paper_scenario(scenario), ran, reference_scheme)
    ref = ranking.reference_values(refs, scenario, metric)
    sessions = ranking.sessions_of(groups, scenario)

    def compare(c: str) -> Comparison | None:
        pair = ranking.paired(values, c, reference_scheme)
        if pair is None:
            return None
        ref_mean = float(np.mean([ref[s] for s in pair.seeds])) if all(s in ref for s in pair.seeds) else None
        margin = ranking.separation_margin(metric, sessions, ref_mean, [means[reference_scheme], means[c]])
        return Comparison(c, pair, margin)

    comparisons = [x for x in map(compare, pool) if x is not None]
    others = [x for x in map(compare, [c for c in ran if c not in pool]) if x is not None]
    second = max(pool, key=lambda c: means[c] if math.isfinite(means[c]) else -math.inf) if pool else None
    other_mean = means[second] if second else math.nan
    gain = gain_percent(means[reference_scheme], other_mean)
    if math.isnan(gain) and other_mean == 0 and means[reference_scheme] > 0:
        gain = math.inf
    return _Measured(scenario, comparisons, others, gain, second, len(values[reference_scheme]))


def _other_note(others: Sequence[Comparison], metric: ranking.Metric) -> str:
    shown = [f"{_diff(c, metric)} ({_STANDING_WORDS[c.standing]} {c.label})" for c in others]
    return f" Not a baseline of the claim: {'; '.join(shown)}." if shown else ""


def claim_verdicts(scenarios: Sequence[str], controllers: Sequence[str], groups: dict[tuple, list],
                   refs: dict[str, dict[str, Any]], reference_scheme: str = "swarmcontrol") -> list[Verdict]:
    """One verdict per claim of the paper that the run's scenarios test (a scenario stands for one of the
    paper's through `paper.paper_scenario`), the abstract's mean over s5 and s6 where both ran in one
    world (the same ``channel.mac``)."""
    from swarm_env import scenarios as registry

    metric = ranking.SUM
    out = []
    measured: dict[str, _Measured] = {}
    for sc in scenarios:
        p = paper_scenario(sc)
        if p not in PAPER_GAIN_PERCENT:
            continue
        m = _measure(sc, controllers, groups, refs, reference_scheme)
        if m is None:
            continue
        measured[sc] = m
        paper = PAPER_GAIN_PERCENT[p]
        outcome, reason = judge(m.comparisons, m.gain, paper, m.second_best or "none")
        out.append(Verdict(f"{p}: SC +{paper:.0f} % over the second best of {', '.join(PAPER_BASELINES[p])}",
                           f"{sc}, {m.seeds} seeds", outcome, reason + "." + _other_note(m.others, metric)))
    first, second = FLIGHT_SCENARIOS
    for a in (sc for sc in measured if paper_scenario(sc) == first):
        for b in (sc for sc in measured if paper_scenario(sc) == second):
            if registry.get(a).channel.mac != registry.get(b).channel.mac:
                continue
            ma, mb = measured[a], measured[b]
            pooled = [Comparison(f"{m.scenario}: {c.label}", c.paired, c.margin)
                      for m in (ma, mb) for c in m.comparisons]
            gain = (ma.gain + mb.gain) / 2.0
            outcome, reason = judge(pooled, gain, PAPER_AVERAGE_GAIN_PERCENT,
                                    f"{a}: {ma.second_best}, {b}: {mb.second_best}")
            out.append(Verdict(f"abstract: SC +{PAPER_AVERAGE_GAIN_PERCENT:.0f} % on average (the mean of s5's and "
                               "s6's gains)", f"{a} and {b}", outcome,
                               reason.replace("its gain over", "its mean gain over") + "."))
    return out


def rule_lines() -> list[str]:
    """The verdict rule in words, for the report."""
    return ["Rule (`experiments.verdict`): each claim is judged on the sum throughput, paired by seed, against "
            "the paper's baselines for its scenario (every other scheme where none of them ran). For each "
            "baseline b, with [lo, hi] the interval of SC − b and m = 10 % of the reference's sum throughput "
            "(of the larger of the two means where there is no reference): **ahead** when lo > 0, **behind** "
            "when hi < 0, a **tie** when the interval contains 0 and lies inside (−m, m), **unresolved** when it "
            "contains 0 and reaches past ±m (or there is one seed). Verdict: **undecided with N seeds** when "
            "some baseline is unresolved; else **reproduced** when SC is ahead of every baseline and its gain "
            "over the second best is at least half the paper's; **partly** when it is ahead of every baseline "
            "with a smaller gain, or ahead of some only; **not reproduced** when it is ahead of none. With "
            "3 seeds a bootstrap interval is the seeds' [min, max]: ahead means SC won on every seed.", ""]


@dataclass(frozen=True)
class SeedNeed:
    scenario: str
    metric: ranking.Metric
    scheme: str
    paired: ranking.Paired
    margin: float
    seeds: int | None
    starved: dict[str, int] | None = None  # Σ ln r: per scheme, the paired seeds where it starved a session


NEED_METRICS = (ranking.LOG_RATE, ranking.SUM)


def seed_needs(scenarios: Sequence[str], controllers: Sequence[str], groups: dict[tuple, list],
               refs: dict[str, dict[str, Any]], reference_scheme: str = "swarmcontrol") -> list[SeedNeed]:
    """Per scenario, metric (Σ ln r, sum throughput) and scheme: the seeds a paired comparison with SC
    needs to separate a difference of `ranking.separation_margin`, from the measured SD."""
    out = []
    for sc in scenarios:
        sessions = ranking.sessions_of(groups, sc)
        for metric in NEED_METRICS:
            values = ranking.seed_values(groups, sc, controllers, metric)
            ref = ranking.reference_values(refs, sc, metric)
            for c in controllers:
                if c == reference_scheme:
                    continue
                pair = ranking.paired(values, c, reference_scheme)
                if pair is None:
                    continue
                ref_mean = float(np.mean([ref[s] for s in pair.seeds])) if all(s in ref for s in pair.seeds) else None
                means = [float(np.mean([values[x][s] for s in pair.seeds])) for x in (reference_scheme, c)]
                margin = ranking.separation_margin(metric, sessions, ref_mean, means)
                starved = None
                if metric.key == ranking.LOG_RATE.key:
                    low = ranking.seed_values(groups, sc, (reference_scheme, c), ranking.MIN_SESSION)
                    starved = {x: sum(low[x].get(s, math.inf) <= RATE_FLOOR_BPS for s in pair.seeds)
                               for x in (reference_scheme, c)}
                out.append(SeedNeed(sc, metric, c, pair, margin, seeds_needed(pair.sd, margin), starved))
    return out


def seed_need_rows(needs: Sequence[SeedNeed]) -> list[list[str]]:
    rows = []
    for n in needs:
        unit = f" {n.metric.unit}" if n.metric.unit else ""
        rows.append([n.scenario, n.metric.label, n.scheme,
                     n.paired.format(n.metric),
                     n.metric.number(n.paired.sd), f"{n.metric.number(n.margin)}{unit}",
                     str(n.seeds) if n.seeds is not None else "n/a (one seed: no SD)", _starved_text(n)])
    return rows


def _starved_text(need: SeedNeed) -> str:
    if not need.starved or not any(need.starved.values()):
        return ""
    return "; ".join(f"{x} starves a session on {k} of {len(need.paired.seeds)}" for x, k in need.starved.items() if k)


SEED_NEED_HEADER = ["scenario", "metric", "vs scheme", "SC − scheme [CI]", "SD of the paired differences",
                    "difference to separate (10 %)", "seeds needed", "seeds with a starved session"]


def max_rows(needs: Sequence[SeedNeed], controllers: Sequence[str]) -> tuple[list[str], list[list[str]]]:
    """The most seeds any scenario needs, per metric and scheme, and over all schemes (which scenario)."""
    schemes = [c for c in controllers if any(n.scheme == c for n in needs)]
    rows = []
    for metric in NEED_METRICS:
        mine = [n for n in needs if n.metric.key == metric.key and n.seeds is not None]
        row = [metric.label]
        for c in [*schemes, None]:
            pool = [n for n in mine if c is None or n.scheme == c]
            top = max(pool, key=lambda n: n.seeds, default=None)
            row.append("n/a" if top is None else
                       f"{top.seeds} ({top.scenario}{'' if c else ', vs ' + top.scheme})")
        rows.append(row)
    return ["metric", *(f"vs {c}" for c in schemes), "any scheme"], rows
