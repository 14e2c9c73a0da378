"""The calibration of each FDM scenario of a sweep, for its report (issue 17's report that decides).

For every scenario in the FDM world (``channel.mac == "fdm"``) the criteria it states
(`swarm_env.scenarios.calibration.criteria_names`) are checked on the designed geometry's mean gains,
with their one-line detail, and on each shadowing draw the sweep ran (its seeds). Everything comes
from gains alone: no controller takes part. The results are cached in the output folder
(``calibration.json``, written atomically), so ``--resume`` does not calibrate again.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from experiments.store import atomic_write_text

CACHE_NAME = "calibration.json"


def calibrations(scenario_names: Sequence[str], seeds: Sequence[int], out_dir: Path) -> dict[str, dict[str, Any]]:
    """Per FDM scenario among ``scenario_names``: ``criteria`` (names), ``mean`` (each criterion's name,
    holds and detail on the mean gains) and ``seeds`` ({seed: {criterion: holds}}), from the cache where
    it has them."""
    from swarm_env import scenarios
    from swarm_env.scenarios.calibration import calibrate, check_criteria, criteria_by_seed, criteria_names

    path = out_dir / CACHE_NAME
    cache: dict[str, dict[str, Any]] = json.loads(path.read_text()) if path.exists() else {}
    out = {}
    for name in scenario_names:
        sc = scenarios.get(name)
        if sc.channel.mac != "fdm":
            continue
        wanted = list(criteria_names(sc))
        entry = cache.get(name)
        if entry is None or entry.get("criteria") != wanted:
            mean = check_criteria(calibrate(sc, None))
            entry = {"criteria": wanted, "shadowing": sc.channel.shadowing_sigma_db > 0,
                     "mean": [{"name": c.name, "holds": c.holds, "detail": c.detail} for c in mean], "seeds": {}}
        missing = [s for s in seeds if str(s) not in entry["seeds"]]
        if missing and not entry["shadowing"]:  # every draw is the mean geometry (as `criteria_by_seed` has it)
            for seed in missing:
                entry["seeds"][str(seed)] = {c["name"]: c["holds"] for c in entry["mean"]}
        elif missing:
            for seed, criteria in criteria_by_seed(sc, missing).items():
                entry["seeds"][str(seed)] = {c.name: c.holds for c in criteria}
        if entry is not cache.get(name) or missing:
            cache[name] = entry
            atomic_write_text(path, json.dumps(cache, indent=1))
        out[name] = entry
    return out


def _seed_text(entry: dict[str, Any], criterion: str, seeds: Sequence[int]) -> str:
    held = [s for s in seeds if entry["seeds"].get(str(s), {}).get(criterion)]
    text = f"{len(held)} of {len(seeds)}"
    failed = [s for s in seeds if s not in held]
    if failed:
        text += f" (fails on seed{'s' if len(failed) > 1 else ''} {', '.join(map(str, failed))})"
    if not entry.get("shadowing", True):
        text += "; no shadowing: every draw is the mean geometry"
    return text


def calibration_rows(entries: dict[str, dict[str, Any]], seeds: Sequence[int]) -> list[list[str]]:
    """One row per (scenario, criterion): holds/fails on the mean gains, its detail, the seed count."""
    rows = []
    for name, entry in entries.items():
        for c in entry["mean"]:
            rows.append([name, f"`{c['name']}`", "holds" if c["holds"] else "**fails**", c["detail"],
                         _seed_text(entry, c["name"], seeds)])
    return rows


HEADER = ["scenario", "criterion", "mean geometry", "detail (mean geometry)", "holds on the run's seeds"]


def explanation() -> list[str]:
    return ["Computed from gains alone by `swarm_env.scenarios.calibration` (no controller takes part): each "
            "criterion the scenario states (`CRITERIA`) on the designed geometry's mean gains, with its one-line "
            "detail, and on the shadowing draw of each seed of this run. `python -m swarm_env.scenarios.calibration "
            "<scenario>` prints the full tables. Cached in `calibration.json`.", ""]
