"""Each scheme's gap to the true-world reference, paired by seed (issue 17's report that decides).

For every scenario in the FDM world (``channel.mac == "fdm"``) and every seed that ran, the
true-world reference (`decomposition.reference.true_world`) gives the best verified Σ ln(r/1 kbit/s)
— holding, and with the free relays allowed to fly first where the scenario has any — and the best
sum throughput. A scheme's run is scored on the same seed by its per-session throughput over the
report window: Σ ln(r/1 kbit/s) with each rate floored at ``RATE_FLOOR_BPS`` (a starved session
counts as ln(0.001) instead of −∞, so means and intervals exist; the floor is stated in the report)
and δ = exp((U_ref − U)/S) − 1 (the geometric-mean rate shortfall, MATH.md §3.5). `experiments.ranking`
ranks the schemes on Σ ln r and three more metrics, each beside the reference and paired with
SwarmControl by seed. References are cached in the output folder (``references.json``, written
atomically), so a resumed sweep does not search again.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from swarm_env.environment.rewards import RATE_FLOOR_BPS  # noqa: F401  (the floor the docstring names)
from swarm_env.environment.rewards import floored_log_utility as floored_log_rate

CACHE_NAME = "references.json"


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
