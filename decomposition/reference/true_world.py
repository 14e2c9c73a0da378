"""The true-world reference: a full-knowledge search scored by stepping the environment itself.

The centralized solvers in this package optimize the optimizers' *model* (smooth capacity, one full
link capacity per link). Schemes are scored on the *truth* (GMSK goodput, a node's one radio
time-shared between its out-links, the channel plan), so their gap must be measured against the best
configuration the truth admits. This module searches static configurations with full knowledge:

* routes: the candidate routes of `swarm_env.scenarios.calibration` (loop-free, ≤ 5 hops, per
  session), every combination;
* sub-bands: the channel plan's rule, then per transmitter every conflict-free alternative (greedy
  passes, kept when the objective improves);
* powers: coordinate search per transmitter over a dB grid below p_max (greedy passes);
* rates: for fixed routes, bands and powers the FDM world's goodputs are fixed (who is on the air
  does not depend on the rates), so the best rates solve a small convex problem exactly —
  max Σ ln r_s (or Σ r_s) s.t. every radio's airtime Σ_{s through i} r_s / g_{i, next_s(i)} ≤ 1 and
  r_s in the sessions' bounds.

The best configurations found by that search are then *verified by stepping the env* (the world's
own `SwarmWorld`, fixed commands, ``periods`` periods, the last ``average_last`` averaged): the
reported figures are the stepped ones. The result is exact within the candidate set and the grids,
not certified global. It needs ``channel.mac == "fdm"`` (under random access the goodputs depend on
the airtimes, and this decomposition does not hold).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from swarm_env.environment.actions import MOTION_HOVER, MOTION_POSITION, Commands
from swarm_env.environment.config import EnvConfig
from swarm_env.environment.world import SwarmWorld
from swarm_env.network.channels import in_link_conflicts, scenario_sub_bands
from swarm_env.network.rate_region import RATE_UNIT_BPS, best_rates
from swarm_env.network.routing import paths_next_hop
from swarm_env.radio.collisions import route_link_goodput
from swarm_env.scenario import Scenario
from swarm_env.scenarios.calibration import calibrate, random_layouts, spread_layout
from swarm_env.units import dbm_to_w

DEFAULT_POWER_STEPS_DB = (0.0, 2.0, 4.0, 7.0, 10.0, 15.0, 20.0, 30.0)
OBJECTIVES = ("log_rate", "sum_rate")
MOTION_ROUTES = 4  # candidate routes per session at each relay layout the motion search tries


class NoCandidateRouteError(ValueError):
    """A session has no candidate route on this draw (every route has a link out of range)."""


@dataclass(frozen=True)
class Configuration:
    """One static configuration: a route, the band and power of every node, the source rates."""

    paths: tuple[tuple[int, ...], ...]
    sub_band: tuple[int, ...]
    tx_power_dbm: tuple[float, ...]
    rate_bps: tuple[float, ...]
    # where the free relays fly to first (None: everyone holds its start position)
    positions_m: tuple[tuple[float, float, float], ...] | None = None

    def next_hop(self, num_nodes: int) -> np.ndarray:
        return paths_next_hop(self.paths, num_nodes)


@dataclass(frozen=True)
class ReferenceResult:
    """The best verified configuration for one objective, and what stepping the env measured."""

    objective: str
    configuration: Configuration
    throughput_bps: tuple[float, ...]  # per session, the stepped average
    log_rate_utility: float  # Σ ln(throughput / 1 kbit/s), stepped
    sum_throughput_bps: float
    predicted_utility: float  # what the search's exact rate solve predicted
    candidates_searched: int

    @property
    def min_session_rate_bps(self) -> float:
        return min(self.throughput_bps)


def true_world_reference(
    scenario: Scenario,
    seed: int = 0,
    *,
    objective: str = "log_rate",
    power_steps_db: Sequence[float] = DEFAULT_POWER_STEPS_DB,
    passes: int = 2,
    verify_top: int = 3,
    periods: int = 20,
    average_last: int = 10,
    max_routes: int = 8,
    motion: bool = False,
    layouts: int = 24,
) -> ReferenceResult:
    """Search as in the module docstring; return the best stepped configuration for ``objective``.

    With ``motion`` the free relays may also fly first: the search runs at the start positions and
    at ``layouts`` relay layouts (the straight spread of the four best start route pairs, then random
    ones from `swarm_env.scenarios.calibration.random_layouts`), each with fewer routes and one pass;
    the best configurations are stepped with the relays flown to their layout before the measured
    periods. Not certified global (MATH.md §3.3: best known)."""
    if objective not in OBJECTIVES:
        raise ValueError(f"objective: got {objective!r}; allowed: {', '.join(OBJECTIVES)}")
    if scenario.channel.mac != "fdm":
        raise ValueError(f"channel.mac: got {scenario.channel.mac!r}; allowed: 'fdm' (the reference needs the "
                         "paper's MAC, where goodputs do not depend on the rates)")
    if not (1 <= average_last <= periods):
        raise ValueError(f"average_last: got {average_last}; allowed: 1 .. periods ({periods})")
    cal = calibrate(scenario, seed, max_routes=max_routes)
    if not cal.combos:
        raise NoCandidateRouteError(f"scenario {scenario.name!r}, seed {seed}: some session has no candidate route")
    search = ConfigurationSearch(scenario, cal.gain, cal.noise_w, objective, tuple(power_steps_db), passes)
    found = [search.best_for(combo.paths) for combo in cal.combos]
    evaluations = search.evaluations
    if motion and any(nd.movable for nd in scenario.nodes):
        ranked = sorted(cal.combos, key=lambda c: -c.utility)[:4]
        targets = [spread_layout(scenario, c.paths) for c in ranked]
        targets += random_layouts(scenario, max(0, layouts - len(targets)), seed)
        for pos in targets:
            moved = calibrate(scenario, seed, positions_m=pos, max_routes=MOTION_ROUTES)
            if not moved.combos:
                continue
            at = ConfigurationSearch(scenario, moved.gain, moved.noise_w, objective, tuple(power_steps_db), 1)
            placed = tuple(tuple(float(x) for x in row) for row in pos)
            for combo in moved.combos:
                config, value = at.best_for(combo.paths)
                found.append((replace(config, positions_m=placed), value))
            evaluations += at.evaluations
    # the best holding candidates and the best flying ones are both stepped (travel can cost what the
    # prediction does not see)
    found.sort(key=lambda item: -item[1])
    held = [f for f in found if f[0].positions_m is None][:verify_top]
    flown = [f for f in found if f[0].positions_m is not None][:verify_top]
    verified = []
    for config, predicted in held + flown:
        throughput = step_configuration(scenario, config, seed, periods=periods, average_last=average_last)
        verified.append((_score(objective, throughput), config, predicted, throughput))
    _, config, predicted, throughput = max(verified, key=lambda v: v[0])
    return ReferenceResult(
        objective=objective, configuration=config, throughput_bps=tuple(float(x) for x in throughput),
        log_rate_utility=log_rate_utility(throughput), sum_throughput_bps=float(np.sum(throughput)),
        predicted_utility=predicted, candidates_searched=evaluations,
    )


def log_rate_utility(throughput_bps: Sequence[float]) -> float:
    """Σ ln(r / 1 kbit/s); a session at 0 gives −inf."""
    r = np.asarray(throughput_bps, dtype=float)
    with np.errstate(divide="ignore"):
        return float(np.sum(np.log(r / RATE_UNIT_BPS)))


def _score(objective: str, throughput: np.ndarray) -> float:
    return log_rate_utility(throughput) if objective == "log_rate" else float(np.sum(throughput))


def step_configuration(scenario: Scenario, config: Configuration, seed: int, *, periods: int = 20,
                       average_last: int = 10) -> np.ndarray:
    """Step the env's world with ``config`` held fixed; the per-session throughput averaged over the
    last ``average_last`` periods."""
    world = SwarmWorld(scenario, EnvConfig(physics="kinematic"))
    try:
        world.reset(seed)
        n, s = world.n, world.num_sessions
        mode = np.full(n, MOTION_HOVER)
        target = world.positions_m.copy()
        if config.positions_m is not None:
            movable = np.array([nd.movable for nd in scenario.nodes])
            goal = np.array(config.positions_m, dtype=float)
            target[movable] = goal[movable]
            mode[movable] = MOTION_POSITION
            travel_s = float(np.max(np.linalg.norm(goal - world.positions_m, axis=1)))
            periods += math.ceil(travel_s / scenario.flight.max_speed_mps / scenario.control_period_s) + 3
        commands = Commands(
            motion_mode=mode, velocity_mps=np.zeros((n, 3)), position_m=target,
            tx_power_dbm=np.array(config.tx_power_dbm, dtype=float), next_hop=config.next_hop(n),
            set_rate=np.ones(s, dtype=bool), source_rate_bps=np.array(config.rate_bps, dtype=float),
            messages=np.zeros((n, world.config.message_size), dtype=np.float32),
            sub_band=np.array(config.sub_band, dtype=np.int64),
        )
        history = []
        for _ in range(periods):
            world.step(commands)
            history.append(world.throughput_bps.copy())
        return np.mean(history[-average_last:], axis=0)
    finally:
        world.close()


class ConfigurationSearch:
    """Bands, powers and exact rates for one route combination (see the module docstring)."""

    def __init__(self, sc: Scenario, gain: np.ndarray, noise_w: float, objective: str,
                 power_steps_db: tuple[float, ...], passes: int) -> None:
        self.sc = sc
        self.gain = gain
        self.noise_w = noise_w
        self.objective = objective
        self.p_min_dbm, self.p_max_dbm = sc.power_limits_dbm()
        self.power_steps_db = power_steps_db
        self.passes = passes
        self.src, self.dst = sc.session_endpoints()
        self.lo = np.array([x.min_rate_bps for x in sc.sessions])
        self.hi = np.array([x.max_rate_bps for x in sc.sessions])
        self.evaluations = 0

    def best_for(self, paths: tuple[tuple[int, ...], ...], *, band: Sequence[int] | None = None,
                 power_dbm: Sequence[float] | None = None, search_bands: bool = True,
                 search_powers: bool = True) -> tuple[Configuration, float]:
        """The best bands, powers and exact rates for ``paths``, searched from ``band`` (default: the
        channel plan's) and ``power_dbm`` (default: p_max); ``search_bands``/``search_powers`` False keep
        that variable at its start (`decomposition.reference.gap_split` fixes a scheme's own)."""
        table = paths_next_hop(paths, self.sc.num_nodes)
        transmitters = sorted({i for p in paths for i in p[:-1]})
        band = scenario_sub_bands(self.sc, table) if band is None else np.array(band, dtype=np.int64)
        power = self.p_max_dbm.copy() if power_dbm is None else np.array(power_dbm, dtype=float)
        value, rates = self._value(paths, transmitters, band, power)
        for _ in range(self.passes if search_bands or search_powers else 0):
            improved = False
            for i in transmitters if search_bands else ():  # sub-bands: every conflict-free alternative
                for c in range(self.sc.channel.num_channels):
                    if c == band[i]:
                        continue
                    trial = band.copy()
                    trial[i] = c
                    if in_link_conflicts(table, self.src, self.dst, trial):
                        continue
                    v, r = self._value(paths, transmitters, trial, power)
                    if _better(v, value):
                        band, value, rates, improved = trial, v, r, True
            for i in transmitters if search_powers else ():  # powers: a dB grid below p_max, one at a time
                for step in self.power_steps_db:
                    level = max(self.p_max_dbm[i] - step, self.p_min_dbm[i])
                    if level == power[i]:
                        continue
                    trial = power.copy()
                    trial[i] = level
                    v, r = self._value(paths, transmitters, band, trial)
                    if _better(v, value):
                        power, value, rates, improved = trial, v, r, True
            if not improved:
                break
        config = Configuration(paths=paths, sub_band=tuple(int(b) for b in band),
                               tx_power_dbm=tuple(float(p) for p in power), rate_bps=tuple(float(r) for r in rates))
        return config, value[0]

    def predicted(self, config: Configuration) -> float:
        """The objective the exact rate solve predicts for ``config``'s routes, bands and powers."""
        transmitters = sorted({i for p in config.paths for i in p[:-1]})
        (value, _), _ = self._value(config.paths, transmitters, np.array(config.sub_band, dtype=np.int64),
                                    np.array(config.tx_power_dbm, dtype=float))
        return value

    def goodput(self, paths: tuple[tuple[int, ...], ...], transmitters: list[int], band: np.ndarray,
                power_dbm: np.ndarray) -> dict[tuple[int, int], float]:
        """GMSK goodput of every route link with every route transmitter on the air (FDM, eq. 1)."""
        on = np.zeros(self.sc.num_nodes)
        on[transmitters] = 1.0
        links = sorted({(i, k) for path in paths for i, k in itertools.pairwise(path)})
        return route_link_goodput(self.sc.channel, self.gain, dbm_to_w(power_dbm), on, band, links, self.noise_w)

    def _value(self, paths, transmitters, band, power_dbm) -> tuple[tuple[float, float], np.ndarray]:
        """((objective, Σ log(1 + goodput/1 kbit/s)), rates): the second entry ranks configurations
        the first cannot (some link dead), so the greedy passes can climb out of them."""
        self.evaluations += 1
        g = self.goodput(paths, transmitters, band, power_dbm)
        value, rates = best_rates(paths, g, self.lo, self.hi, self.objective)
        return (value, float(np.sum(np.log1p(np.array(list(g.values())) / RATE_UNIT_BPS)))), rates


def _better(a: tuple[float, float], b: tuple[float, float]) -> bool:
    if a[0] > b[0] + 1e-9:
        return True
    return a[0] == b[0] and a[1] > b[1] + 1e-9
