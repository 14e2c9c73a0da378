"""compare: scenarios × schemes × seeds under one objective — the paper's Figs. 7 and 12.

The table gives each scheme's network throughput per scenario, and SwarmControl's gain over the
second-best scheme beside the paper's (52/90/208 % on s1–s3 against BR/NC; 87/231 % on s5/s6
against BR/NC/JOTP). The second best is taken among the paper's baselines for that scenario when
they ran, else among every other scheme that ran.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from experiments import plots
from experiments.paper import PAPER_AVERAGE_GAIN_PERCENT, PAPER_BASELINES, PAPER_GAIN_PERCENT, paper_scenario
from experiments.report import estimate, fmt, group_summaries, markdown_table, mean_steps, pct
from experiments.spec import RunSpec, UsageError, check_objectives
from experiments.stats import FAILED_MARK, NEVER_SETTLES_MARK, gain_percent
from experiments.studies import options
from experiments.studies.common import (
    Sweep,
    common_fields,
    protocol_lines,
    resolve,
)

NAME = "compare"
TITLE = "Scheme comparison (paper Figs. 7 and 12)"
DEFAULTS = options.DEFAULTS[NAME]
SC = "swarmcontrol"
FLIGHT_SCENARIOS = ("s5", "s6")  # the abstract's 159 % is the mean of their gains (MATH.md §5: an inference)
KBPS = 1e3


add_arguments = options.add_compare_arguments  # defined there so that --help imports nothing heavy


def check_objective_schemes(objective: str, controllers: tuple[str, ...]) -> None:
    if objective != "max_log_rate" and "jotp" in controllers:
        raise UsageError(f"--objective: got {objective!r} with jotp; allowed for jotp: max_log_rate "
                         f"(drop jotp from --controllers to use {objective})")


def build_specs(args: argparse.Namespace) -> tuple[Sweep, list[RunSpec]]:
    sweep = resolve(args, DEFAULTS)
    check_objectives("--objective", [args.objective])
    check_objective_schemes(args.objective, sweep.controllers)
    specs = [RunSpec(study=NAME, scenario=sc, controller=c, seed=seed, objective=args.objective,
                     min_sinr_db=args.min_sinr_db, **common_fields(sweep, c))
             for sc in sweep.scenarios for c in sweep.controllers for seed in sweep.seeds]
    return sweep, specs


def protocol(sweep: Sweep, args: argparse.Namespace) -> list[str]:
    layers = (f"SwarmControl's directive optimizes {', '.join(sweep.layers)} (--layers)" if sweep.layers else
              "SwarmControl's directive optimizes motion, physical, network and transport where nodes may fly, "
              "else the last three (hold mode), as in the paper")
    return protocol_lines(sweep, [f"objective: {args.objective}; {layers}"])


def second_best(scenario: str, means: dict[str, float]) -> tuple[str | None, float]:
    """The best non-SwarmControl scheme among the paper's baselines for the scenario ``scenario`` stands for
    (those that ran), else among all others."""
    from experiments.verdict import baseline_pool

    pool = baseline_pool(paper_scenario(scenario), list(means), SC)
    if not pool:
        return None, float("nan")
    best = max(pool, key=lambda c: means[c] if means[c] == means[c] else -1.0)
    return best, means[best]


def gain_rows(sweep: Sweep, groups: dict[tuple, list]) -> list[list[str]]:
    from swarm_env import scenarios

    rows, flight_gains = [], {}
    for sc in sweep.scenarios:
        means = {c: estimate(groups.get((sc, c), []), "throughput_bps").mean for c in sweep.controllers}
        if SC not in means:
            continue
        other, other_mean = second_best(sc, means)
        stands_for = paper_scenario(sc) or ""
        paper = PAPER_GAIN_PERCENT.get(stands_for)
        gain = gain_percent(means[SC], other_mean)
        flight_gains.setdefault((scenarios.get(sc).channel.mac, stands_for), gain)
        rows.append([sc, fmt(means[SC], 1, KBPS, FAILED_MARK),
                     f"{other} ({fmt(other_mean, 1, KBPS, FAILED_MARK)})" if other else "n/a",
                     pct(gain), f"{paper:.0f} %" if paper is not None else "— (not reported)",
                     ", ".join(PAPER_BASELINES.get(stands_for, ())) or "—"])
    for mac in dict.fromkeys(mac for mac, _ in flight_gains):  # one mean per world where s5 and s6 both ran
        if all((mac, sc) in flight_gains for sc in FLIGHT_SCENARIOS):
            mean_gain = sum(flight_gains[(mac, sc)] for sc in FLIGHT_SCENARIOS) / len(FLIGHT_SCENARIOS)
            rows.append([f"mean of s5, s6 ({mac})", "", "", pct(mean_gain),
                         f"{PAPER_AVERAGE_GAIN_PERCENT:.0f} % (abstract)", ""])
    return rows


def _verdict_section(sweep: Sweep, groups: dict[tuple, list], refs: dict, objective: str) -> list[str]:
    """One verdict per claim of the paper that the run tests, the rule, and what it does not test."""
    from experiments import verdict

    parts = ["## Verdicts on the paper's claims", ""]
    if objective != verdict.CLAIM_OBJECTIVE:
        return [*parts, f"The paper's scheme comparisons ran under {verdict.CLAIM_OBJECTIVE}; this run used "
                f"{objective}, so no claim is judged.", ""]
    verdicts = verdict.claim_verdicts(sweep.scenarios, sweep.controllers, groups, refs, SC)
    parts += [f"- **{v.claim}** (measured on {v.measured_on}): **{v.outcome}** — {v.reason}" for v in verdicts]
    if not verdicts:
        parts.append("- none: no scenario of this run stands for one of the paper's scheme comparisons "
                     "(or SwarmControl did not run)")
    parts.append("")
    tested = {paper_scenario(sc) for sc in sweep.scenarios}
    untested = [f"{p} (+{g:.0f} %)" for p, g in PAPER_GAIN_PERCENT.items() if p not in tested]
    if not all(p in tested for p in FLIGHT_SCENARIOS):
        untested.append(f"the abstract's mean of s5 and s6 (+{PAPER_AVERAGE_GAIN_PERCENT:.0f} %)")
    if untested:
        parts += [f"Claims this run does not test (their scenarios did not run): {', '.join(untested)}.", ""]
    why = {True: "the paper compares objectives there, not schemes: `swarmcontrol relay`",
           False: "it stands for none of the paper's scenarios"}
    no_claim = [f"{sc} ({why[paper_scenario(sc) is not None]})"
                for sc in sweep.scenarios if paper_scenario(sc) not in PAPER_GAIN_PERCENT]
    if no_claim:
        parts += [f"Scenarios of this run with no scheme-comparison claim: {', '.join(no_claim)}.", ""]
    return parts + verdict.rule_lines()


def _ranking_section(sweep: Sweep, groups: dict[tuple, list], refs: dict, motion: bool) -> list[str]:
    from experiments import ranking

    parts = ["## Ranking per scenario (four metrics; paired with SwarmControl by seed; gap to the true-world "
             "reference on FDM scenarios)", "", *ranking.explanation(motion, bool(refs))]
    for sc in sweep.scenarios:
        rows = ranking.ranking_rows(sc, sweep.controllers, groups, refs, SC)
        if rows:
            parts += [f"### {sc}", "", markdown_table(ranking.HEADER, rows), ""]
    return parts


def _seeds_section(sweep: Sweep, groups: dict[tuple, list], refs: dict) -> list[str]:
    from experiments import verdict

    needs = verdict.seed_needs(sweep.scenarios, sweep.controllers, groups, refs, SC)
    if not needs:
        return []
    header, top = verdict.max_rows(needs, sweep.controllers)
    return ["## Seeds needed for a paired comparison with SwarmControl", "",
            "How many seeds a paired comparison needs so that a true paired difference of 10 % is separated: the "
            "fewest n >= 3 with 1.96·SD/√n below it (normal approximation, SD of this run's paired differences "
            "SC − scheme). 10 % of the reference's sum throughput (of the larger of the two schemes' means where "
            "there is no reference); for Σ ln r 10 % in every session's rate, S·ln 1.1 (δ = 10 %: a difference of "
            "logs, whatever the reference). The SD comes from this run's seeds, so with few seeds the count is "
            "itself rough. A session starved on some seeds (its rate floored at 1 bit/s: ln 0.001 = −6.9; last "
            "column) or nearly starved (1 kbit/s instead of 125 costs ln 125 = 4.8) swings Σ ln r by several "
            "units, so its paired SD, and the seeds Σ ln r needs, are set by how often a scheme (nearly) starves "
            "a session rather than by the rates it gives.", "",
            markdown_table(verdict.SEED_NEED_HEADER, verdict.seed_need_rows(needs)), "",
            "The most seeds any scenario of this run needs (the scenario that needs them):", "",
            markdown_table(header, top), ""]


def _calibration_section(fdm: list[str], sweep: Sweep, out_dir: Path) -> list[str]:
    from experiments import calibration_report

    entries = calibration_report.calibrations(fdm, sweep.seeds, out_dir)
    if not entries:
        return []
    return ["## Calibration of the FDM scenarios (from gains alone)", "",
            markdown_table(calibration_report.HEADER, calibration_report.calibration_rows(entries, sweep.seeds)), "",
            *calibration_report.explanation()]


def _decision_sections(sweep: Sweep, groups: dict[tuple, list], args: argparse.Namespace, out_dir: Path,
                       prefix: str) -> tuple[list[str], list[Path]]:
    """The verdicts, the ranking on four metrics (with the true-world reference on FDM scenarios), the
    seeds needed, the FDM scenarios' calibration, and the plot of Σ ln r with the references."""
    from experiments import ranking, reference_gap
    from swarm_env import scenarios

    fdm = [sc for sc in sweep.scenarios if scenarios.get(sc).channel.mac == "fdm"]
    motion = not sweep.layers or "motion" in sweep.layers
    refs = reference_gap.references(fdm, sweep.seeds, motion, out_dir) if fdm else {}
    missing = [f"{key} ({ref['unavailable']})" for key, ref in sorted(refs.items())
               if "unavailable" in ref and key.split("/")[0] in fdm and int(key.split("/")[1]) in sweep.seeds]
    note = ([f"No true-world reference on these seeds (left out of every gap): {'; '.join(missing)}.", ""]
            if missing else [])
    parts = [*_verdict_section(sweep, groups, refs, getattr(args, "objective", "max_log_rate")),
             *note,
             *_ranking_section(sweep, groups, refs, motion), *_seeds_section(sweep, groups, refs),
             *_calibration_section(fdm, sweep, out_dir)]
    panels = {}
    for sc in sweep.scenarios:  # the sweep's scheme order in every panel
        ranked = {line.scheme: line.estimate for line in ranking.rank(ranking.LOG_RATE, sc, sweep.controllers, groups,
                                                                     refs, SC)}
        if ranked:
            panels[sc] = {c: ranked[c] for c in sweep.controllers if c in ranked}
    references = {sc: (float(sum(v.values()) / len(v)) if (v := ranking.reference_values(refs, sc, ranking.LOG_RATE))
                       else None) for sc in panels}
    files = [plots.scheme_panels(
        out_dir / f"{prefix}_log_rate.png",
        f"Σ ln(r/1 kbit/s) per scheme (mean, 95 % CI over {len(sweep.seeds)} seed(s); rates floored at 1 bit/s)",
        panels, references, "Σ ln(r / 1 kbit/s)", "true-world reference (mean over seeds)")] if panels else []
    return parts, files


def report(records: list[dict[str, Any]], sweep: Sweep, args: argparse.Namespace, out_dir: Path,
           prefix: str = NAME) -> tuple[str, list[Path]]:
    """Markdown sections and PNG plots for a comparison."""
    groups = group_summaries(records, lambda s: (s["scenario"], s["controller"]))
    header = ["scenario", *sweep.controllers]
    runs = len(sweep.seeds)
    table = [[sc, *(estimate(groups.get((sc, c), []), "throughput_bps", runs).format(KBPS)
                    for c in sweep.controllers)] for sc in sweep.scenarios]
    parts = [f"## Network throughput (kbit/s, mean [95 % CI] over {len(sweep.seeds)} seeds)", "",
             markdown_table(header, table), ""]
    same = [sc for sc in sweep.scenarios if len(sweep.seeds) > 1 and all(
        len({s["throughput_bps"] for s in groups.get((sc, c), [])}) == 1 for c in sweep.controllers)]
    if same:
        parts += [f"On {', '.join(same)} every seed gave the same run (an interval of zero width): the seed drives "
                  "shadowing, fading and message loss, and these scenarios have none (e.g. the anechoic chamber "
                  "of s5/s6).", ""]
    gains = gain_rows(sweep, groups)
    if gains:
        parts += ["## SwarmControl's gain over the second-best scheme, ours vs the paper's", "",
                  markdown_table(["scenario", "SC (kbit/s)", "second best (kbit/s)", "SC gain (ours)",
                                  "SC gain (paper)", "paper's baselines"], gains), "",
                  "The paper compares SC with BR and NC on s1–s3 and with BR, NC and JOTP on s5/s6; it "
                  "reports no scheme comparison on s4 (second best there: any other scheme that ran).", ""]
    decision, decision_files = _decision_sections(sweep, groups, args, out_dir, prefix)
    parts += decision
    detail_rows = []
    for sc in sweep.scenarios:
        for c in sweep.controllers:
            g = groups.get((sc, c), [])
            detail_rows.append([sc, c, estimate(g, "min_session_throughput_bps", runs).format(KBPS),
                                estimate(g, "jain_fairness", runs).format(1, 3),
                                estimate(g, "tx_power_total_w", runs).format(1e-3, 1),
                                estimate(g, "settle_s", runs).format(1, 1, NEVER_SETTLES_MARK),
                                estimate(g, "act_s_per_step", runs).format(1e-3, 2),
                                sum(int(s.get("policy_failures") or 0) for s in g)])
    parts += ["## Per-run details (mean [95 % CI])", "",
              markdown_table(["scenario", "scheme", "worst session (kbit/s)", "Jain fairness", "total tx power (mW)",
                              "settling time (s)", "controller time per period (ms, all nodes)",
                              "policy failures (node-steps)"], detail_rows), "",
              "Settling time: first time after which the 3-period moving mean of the network throughput stays "
              f"within ±10 % of its final-window mean ({NEVER_SETTLES_MARK}: it never does).", ""]
    files = [plots.grouped_bars(
        out_dir / f"{prefix}_throughput.png",
        f"Network throughput per scheme (mean, 95 % CI over {len(sweep.seeds)} seed(s), last {sweep.window} s)",
        list(sweep.scenarios),
        {c: [estimate(groups.get((sc, c), []), "throughput_bps", runs) for sc in sweep.scenarios]
         for c in sweep.controllers},
        "network throughput (kbit/s)", KBPS), *decision_files]
    by_run = {}
    for r in records:
        by_run.setdefault((r["summary"]["scenario"], r["summary"]["controller"]), []).append(r)
    panels = {sc: {c: mean_steps(by_run.get((sc, c), []), "network_throughput_bps") for c in sweep.controllers
                   if by_run.get((sc, c))} for sc in sweep.scenarios}
    files.append(plots.time_series_grid(
        out_dir / f"{prefix}_throughput_time.png",
        f"Network throughput over time (mean of {len(sweep.seeds)} seed(s))", panels, "time (s)",
        "network throughput (kbit/s)", KBPS))
    return "\n".join(parts), files
