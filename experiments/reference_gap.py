"""Each scheme's gap to the true-world reference, paired by seed (issue 17's report that decides).

For every scenario in the FDM world (``channel.mac == "fdm"``) and every seed that ran, the
true-world reference (`decomposition.reference.true_world`) gives the best verified Σ ln(r/1 kbit/s)
— holding, and with the free relays allowed to fly first where the scenario has any — and the best
sum throughput. A scheme's run is scored on the same seed by its per-session throughput over the
report window: Σ ln(r/1 kbit/s) with each rate floored at ``RATE_FLOOR_BPS`` (a starved session
counts as ln(0.001) instead of −∞, so means and intervals exist; the floor is stated in the table),
δ = exp((U_ref − U)/S) − 1 (the geometric-mean rate shortfall, MATH.md §3.5), and the paired
difference U_scheme − U_SwarmControl per seed with a bootstrap interval of its mean. References are
cached in the output folder (``references.json``, written atomically), so a resumed sweep does not
search again.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.stats import bootstrap_ci

RATE_FLOOR_BPS = 1.0  # a starved session scores ln(1 bit/s / 1 kbit/s)
RATE_UNIT_BPS = 1_000.0
CACHE_NAME = "references.json"


def floored_log_rate(rates_bps: Sequence[float]) -> float:
    """Σ ln(max(r, floor) / 1 kbit/s)."""
    r = np.maximum(np.asarray(rates_bps, dtype=float), RATE_FLOOR_BPS)
    return float(np.sum(np.log(r / RATE_UNIT_BPS)))


def shortfall(reference_utility: float, utility: float, sessions: int) -> float:
    """δ = exp((U_ref − U)/S) − 1; NaN where the reference itself starves a session."""
    if not math.isfinite(reference_utility):
        return math.nan
    return math.exp((reference_utility - utility) / sessions) - 1.0


def references(scenario_names: Sequence[str], seeds: Sequence[int], motion: bool, out_dir: Path,
               progress: Any = None) -> dict[str, dict[str, Any]]:
    """The reference figures per "scenario/seed" for the FDM scenarios among ``scenario_names``,
    read from the cache when present."""
    from decomposition.reference.true_world import NoCandidateRouteError, true_world_reference
    from swarm_env import scenarios
    from swarm_env.files import atomic_write_text

    cache_path = out_dir / CACHE_NAME
    cache: dict[str, dict[str, Any]] = json.loads(cache_path.read_text()) if cache_path.exists() else {}
    for name in scenario_names:
        sc = scenarios.get(name)
        if sc.channel.mac != "fdm":
            continue
        flies = motion and any(nd.movable for nd in sc.nodes)
        for seed in seeds:
            key = f"{name}/{seed}"
            if key in cache and cache[key].get("motion") == flies:
                continue
            try:
                hold = true_world_reference(sc, seed)
                moved = true_world_reference(sc, seed, motion=True) if flies else hold
                total = true_world_reference(sc, seed, objective="sum_rate", motion=flies)
            except NoCandidateRouteError as exc:  # this draw's shadowing leaves a session without a route
                cache[key] = {"motion": flies, "unavailable": str(exc)}
                atomic_write_text(cache_path, json.dumps(cache, indent=1))
                continue
            cache[key] = {
                "motion": flies,
                "hold_utility": floored_log_rate(hold.throughput_bps),
                "utility": max(floored_log_rate(hold.throughput_bps), floored_log_rate(moved.throughput_bps)),
                "min_session_bps": max(min(hold.throughput_bps), min(moved.throughput_bps)),
                "sum_bps": total.sum_throughput_bps,
                "rates_bps": list(moved.throughput_bps if flies else hold.throughput_bps),
            }
            atomic_write_text(cache_path, json.dumps(cache, indent=1))
            if progress is not None:
                progress(key)
    return cache


def gap_rows(scenario_names: Sequence[str], controllers: Sequence[str], groups: dict[tuple, list],
             refs: dict[str, dict[str, Any]], reference_scheme: str = "swarmcontrol") -> list[list[str]]:
    """One row per (FDM scenario, scheme): U, δ, the minimum session and sum throughput beside the
    reference's, and the paired difference to ``reference_scheme``."""
    rows = []
    for name in scenario_names:
        runs_of = {c: {int(s["seed"]): s for s in groups.get((name, c), [])} for c in controllers}
        seeds = sorted({seed for c in controllers for seed in runs_of[c]
                        if "utility" in refs.get(f"{name}/{seed}", {})})
        if not seeds:
            continue
        ref_u = [refs[f"{name}/{s}"]["utility"] for s in seeds]
        ref_min = float(np.mean([refs[f"{name}/{s}"]["min_session_bps"] for s in seeds]))
        ref_sum = float(np.mean([refs[f"{name}/{s}"]["sum_bps"] for s in seeds]))
        ranked = []
        for c in controllers:
            per = [(s, runs_of[c][s]) for s in seeds if s in runs_of[c]]
            if not per:
                continue
            sessions = int(per[0][1].get("num_sessions") or 2)
            u = [floored_log_rate(_session_rates(run, sessions)) for _, run in per]
            delta = [shortfall(refs[f"{name}/{s}"]["utility"], ui, sessions) for (s, _), ui in zip(per, u, strict=True)]
            paired = [floored_log_rate(_session_rates(runs_of[c][s], sessions))
                      - floored_log_rate(_session_rates(runs_of[reference_scheme][s], sessions))
                      for s, _ in per if s in runs_of.get(reference_scheme, {})]
            ranked.append((float(np.mean(u)), c, u, delta, paired, per))
        ranked.sort(key=lambda item: -item[0])
        for rank, (_, c, u, delta, paired, per) in enumerate(ranked, start=1):
            u_est = bootstrap_ci(u)
            d_est = bootstrap_ci(delta, (-1.0, math.inf))
            mins = float(np.mean([run["min_session_throughput_bps"] for _, run in per]))
            sums = float(np.mean([run["throughput_bps"] for _, run in per]))
            pair = "—" if c == reference_scheme or not paired else bootstrap_ci(paired).format(1, 2)
            rows.append([name, str(rank), c, u_est.format(1, 2), _pct(d_est), f"{mins / 1e3:.1f} / {ref_min / 1e3:.1f}",
                         f"{sums / 1e3:.1f} / {ref_sum / 1e3:.1f}", pair,
                         f"{float(np.mean(ref_u)):.2f}"])
    return rows


def _session_rates(summary: dict[str, Any], sessions: int) -> list[float]:
    return [float(summary.get(f"session{j}_throughput_bps") or 0.0) for j in range(sessions)]


def _pct(est: Any) -> str:
    if est.n == 0 or not math.isfinite(est.mean):
        return "n/a (the reference starves a session)"
    text = f"{100 * est.mean:.0f} %"
    if est.n >= 2 and math.isfinite(est.low) and math.isfinite(est.high):
        text += f" [{100 * est.low:.0f}, {100 * est.high:.0f}]"
    return text


HEADER = ["scenario", "rank", "scheme", "Σ ln(r/1 kbit/s) [CI]", "δ vs reference [CI]",
          "min session: scheme / reference (kbit/s)", "sum: scheme / reference (kbit/s)",
          "U − U_SC, paired by seed [CI]", "reference Σ ln r"]


def explanation(motion: bool) -> list[str]:
    flown = ("with the free relays allowed to fly first (the better of holding and flying)" if motion
             else "holding every node where it starts")
    return [f"The reference is the true-world search of `decomposition.reference.true_world` on the same seed, "
            f"{flown}; its sum column is the best sum throughput (a different configuration). Rates are floored at "
            f"{RATE_FLOOR_BPS:.0f} bit/s in Σ ln r, so a starved session costs ln(0.001) = −6.9; "
            "δ = exp((U_ref − U)/S) − 1. Schemes are ranked by their mean Σ ln r.", ""]
