"""Where a scheme loses against the true-world reference: its gap split by layer.

A scheme's end state fixes, at once, its routes, its sub-bands, its powers and its source rates.
Relaxing them one layer at a time with the reference's own full-knowledge search
(`decomposition.reference.true_world`) gives a chain of ever larger problems:

====================  ===============================================================================
rung                  what is kept from the scheme's end state; everything else is searched
====================  ===============================================================================
``run``               everything (the utility the run measured)
``rates``             routes, bands, powers: the exact best rates for its goodputs
``powers``            routes and bands: powers searched (from its own), then the best rates
``bands``             routes: bands and powers searched (the reference's search for those routes)
``reference``         nothing: the true-world reference (routes, and relay positions where nodes fly)
====================  ===============================================================================

Each candidate is scored by stepping the env, as the reference is, with the free relays at the
scheme's end positions. Every relaxation admits the configurations of the one before it, so its
optimum is at least as good; the search is greedy, so each rung reports the best value known
for its problem: the running maximum along the chain. The gap U_ref − U_run then splits exactly
into the four differences: the rate control loop, power control, the band choice, and the routes
(with motion, the relay positions too). A scheme whose end routes are broken has no finite value
on the first three rungs: the whole gap is the routes'. The end state is the last period's; where a
scheme changed its configuration inside the measured window, its run can be worth more than its end
state, and the running maximum then credits the difference to the later rungs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from decomposition.reference.true_world import (
    DEFAULT_POWER_STEPS_DB,
    Configuration,
    ConfigurationSearch,
    step_configuration,
)
from swarm_env.environment.rewards import floored_log_utility
from swarm_env.scenario import Scenario
from swarm_env.scenarios.calibration import calibrate

RUNGS = ("run", "rates", "powers", "bands", "reference")


@dataclass(frozen=True)
class EndState:
    """What a scheme left at the end of a run: per session its path (None: broken), every node's band
    and power, and where the nodes are (None: at their start positions)."""

    paths: tuple[tuple[int, ...] | None, ...]
    sub_band: tuple[int, ...]
    tx_power_dbm: tuple[float, ...]
    positions_m: tuple[tuple[float, float, float], ...] | None = None


@dataclass(frozen=True)
class GapSplit:
    """Best known Σ ln r per rung (running maximum, `RUNGS` order) and the gap each layer accounts for."""

    scenario: str
    seed: int
    utility: dict[str, float]

    @property
    def parts(self) -> dict[str, float]:
        """Σ ln r the rate loop, power control, bands and routes each leave on the table (sum: the gap)."""
        u = self.utility
        return {"rates": u["rates"] - u["run"], "powers": u["powers"] - u["rates"],
                "bands": u["bands"] - u["powers"], "routes": u["reference"] - u["bands"]}

    def delta(self, num_sessions: int) -> float:
        """δ = exp((U_ref − U_run)/S) − 1, the report's gap."""
        return math.exp((self.utility["reference"] - self.utility["run"]) / max(num_sessions, 1)) - 1.0


def split_gap(scenario: Scenario, seed: int, end: EndState, run_utility: float, reference_utility: float, *,
              periods: int = 20, average_last: int = 10) -> GapSplit:
    """The chain of the module docstring for one run. ``run_utility`` and ``reference_utility`` are the
    floored Σ ln r the run and the reference measured (`floored_log_utility`)."""
    n = scenario.num_nodes
    if len(end.sub_band) != n or len(end.tx_power_dbm) != n:
        raise ValueError(f"end state: got {len(end.sub_band)} bands and {len(end.tx_power_dbm)} powers; "
                         f"allowed: one per node ({n})")
    if len(end.paths) != len(scenario.sessions):
        raise ValueError(f"end state paths: got {len(end.paths)}; allowed: one per session ({len(scenario.sessions)})")
    values = {"run": float(run_utility)}
    if all(p is not None for p in end.paths):
        paths = tuple(tuple(int(i) for i in p) for p in end.paths)  # type: ignore[union-attr]
        positions = None if end.positions_m is None else np.asarray(end.positions_m, dtype=float)
        cal = calibrate(scenario, seed, positions_m=positions)
        search = ConfigurationSearch(scenario, cal.gain, cal.noise_w, "log_rate", DEFAULT_POWER_STEPS_DB, passes=2)
        fixed = {"rates": (False, False), "powers": (False, True), "bands": (True, True)}
        for rung, (bands, powers) in fixed.items():
            config, _ = search.best_for(paths, band=end.sub_band, power_dbm=end.tx_power_dbm,
                                        search_bands=bands, search_powers=powers)
            if rung == "bands":  # the reference's own start: the plan's bands at p_max
                plan, _ = search.best_for(paths)
                config = plan if search.predicted(plan) > search.predicted(config) else config
            placed = Configuration(paths=config.paths, sub_band=config.sub_band, tx_power_dbm=config.tx_power_dbm,
                                   rate_bps=config.rate_bps, positions_m=end.positions_m)
            stepped = step_configuration(scenario, placed, seed, periods=periods, average_last=average_last)
            values[rung] = floored_log_utility(stepped)
    values["reference"] = float(reference_utility)
    best = -math.inf
    chained = {}
    for rung in RUNGS:
        best = max(best, values.get(rung, -math.inf))
        chained[rung] = best
    return GapSplit(scenario=scenario.name, seed=int(seed), utility=chained)


__all__ = ["RUNGS", "EndState", "GapSplit", "floored_log_utility", "split_gap"]
