"""SwarmControl's cross-layer plan: routes, sub-bands and powers searched jointly on the link-state table.

Bellman–Ford over neighbours one hop closer, a band step per transmitter and a power step per
transmitter each see one variable of one node. The Σ ln r optimum of the FDM world often needs a
joint move none of them takes alone: two sessions merged onto one relay chain, whose radios
time-share instead of interfering, with every band re-assigned at once (MATH.md §5; the gap split of
`experiments.gap_split` puts most of SwarmControl's shortfall there). The plan searches that space
on the model a node can build from what it measured and heard — the flooded gain table
(`controllers.link_state`) and the radio parameters of the mission configuration:

* candidate routes: every loop-free path of at most ``max_hops`` hops over links in radio range at
  p_max, per active session, fewest hops then strongest weakest link first, the first
  ``max_routes`` (`swarm_env.scenarios.calibration.candidate_routes`);
* for every combination, the bands, powers and exact best rates of
  `decomposition.reference.true_world.ConfigurationSearch` — the same search the true-world
  reference runs, here on the *measured* gains and the GMSK goodput model, never on the env.

The planned rates are what the model says the links deliver, with every radio's airtime shared
between its out-links. The search is a pure function of (mission configuration, gain table, active
sessions), so every node that holds the same table computes the same plan; `plan_configuration`
memoises it per process (several simulated nodes in one process then do the work once).
"""

from __future__ import annotations

import hashlib
import itertools
import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from decomposition.reference.true_world import DEFAULT_POWER_STEPS_DB, Configuration, ConfigurationSearch
from swarm_env.environment.rewards import RATE_FLOOR_BPS, RATE_REFERENCE_BPS
from swarm_env.radio.range import in_radio_range
from swarm_env.scenario import Scenario
from swarm_env.scenarios.calibration import candidate_routes
from swarm_env.units import dbm_to_w

PLAN_MAX_HOPS = 5
CLEAN_GOODPUT_FRACTION = 0.95
PLAN_MAX_ROUTES = 8  # per session, as the true-world reference's default
PLAN_PASSES = 2
_CACHE_SIZE = 64
_cache: OrderedDict[tuple, Plan | None] = OrderedDict()


@dataclass(frozen=True)
class Plan:
    """A joint configuration of the active sessions, in network node indices."""

    sessions: tuple[int, ...]  # the planned (active) sessions, in order
    paths: tuple[tuple[int, ...], ...]  # one per planned session
    sub_band: tuple[int, ...]  # per node
    tx_power_dbm: tuple[float, ...]  # per node
    rate_bps: tuple[float, ...]  # per planned session
    # Σ ln(r / 1 kbit/s) the model predicts, an active session left out counted starved (ln of 1 bit/s)
    predicted_utility: float
    # where the free relays fly to (None: everyone holds); gains there are the fitted model's
    positions_m: tuple[tuple[float, float, float], ...] | None = None
    active: tuple[int, ...] = ()  # the sessions active when it was planned (a superset of ``sessions``)

    def next_hop(self, node: int) -> dict[int, int]:
        """session -> the planned next hop of ``node`` (sessions whose planned path runs through it)."""
        out: dict[int, int] = {}
        for s, path in zip(self.sessions, self.paths, strict=True):
            for a, b in itertools.pairwise(path):
                if a == node:
                    out[s] = b
        return out

    def rate(self, session: int) -> float | None:
        return self.rate_bps[self.sessions.index(session)] if session in self.sessions else None

    def transmits(self, node: int) -> bool:
        return any(node in path[:-1] for path in self.paths)


def plan_key(scenario: Scenario, gain: np.ndarray, noise_w: float, active: tuple[bool, ...]) -> tuple:
    digest = hashlib.sha1(np.ascontiguousarray(gain, dtype=np.float64).tobytes()).hexdigest()
    return (id(scenario), scenario.name, digest, float(noise_w), active)


def remembered(key: tuple, compute: Callable[[], Plan | None]) -> Plan | None:
    """``compute()``, memoised per process on ``key`` (least recently used out beyond ``_CACHE_SIZE``)."""
    if key in _cache:
        _cache.move_to_end(key)
        return _cache[key]
    plan = compute()
    _cache[key] = plan
    while len(_cache) > _CACHE_SIZE:
        _cache.popitem(last=False)
    return plan


def plan_configuration(scenario: Scenario, gain: np.ndarray, noise_w: float,
                       active: tuple[bool, ...]) -> Plan | None:
    """The best joint configuration of the ``active`` sessions on ``gain`` (module docstring). A session
    with no candidate route is left out (counted starved); None when no active session has one."""
    flags = tuple(bool(a) for a in active)
    return remembered(plan_key(scenario, gain, noise_w, flags),
                      lambda: _search(scenario, np.asarray(gain, dtype=float), float(noise_w), flags))


def predicted_utility(scenario: Scenario, gain: np.ndarray, noise_w: float, plan: Plan) -> float:
    """What the model predicts for ``plan``'s routes, bands and powers on ``gain`` (exact rates)."""
    sub = planned_scenario(scenario, plan.sessions)
    search = ConfigurationSearch(sub, np.asarray(gain, dtype=float), float(noise_w), "log_rate", (), 0)
    config = Configuration(paths=plan.paths, sub_band=plan.sub_band, tx_power_dbm=plan.tx_power_dbm,
                           rate_bps=plan.rate_bps)
    return float(search.predicted(config)) + starved_terms(len(plan.active) - len(plan.sessions))


def starved_terms(count: int) -> float:
    """What ``count`` starved sessions add to the floored Σ ln r (each at the 1 bit/s floor)."""
    return count * math.log(RATE_FLOOR_BPS / RATE_REFERENCE_BPS)


def links_clean(scenario: Scenario, gain: np.ndarray, noise_w: float, plan: Plan) -> bool:
    """Does every link of ``plan`` carry at least ``CLEAN_GOODPUT_FRACTION`` of the raw bit rate on
    ``gain``? (Then no relay position can raise what the plan delivers.)"""
    sub = planned_scenario(scenario, plan.sessions)
    search = ConfigurationSearch(sub, np.asarray(gain, dtype=float), float(noise_w), "log_rate", (), 0)
    transmitters = sorted({i for p in plan.paths for i in p[:-1]})
    goodput = search.goodput(plan.paths, transmitters, np.array(plan.sub_band, dtype=np.int64),
                             np.array(plan.tx_power_dbm, dtype=float))
    floor = CLEAN_GOODPUT_FRACTION * scenario.channel.raw_bit_rate_bps
    return bool(goodput) and min(goodput.values()) >= floor


def planned_scenario(scenario: Scenario, sessions: tuple[int, ...]) -> Scenario:
    if len(sessions) == len(scenario.sessions):
        return scenario
    return scenario.with_changes(sessions=tuple(scenario.sessions[s] for s in sessions))


def ranked_configurations(sub: Scenario, gain: np.ndarray, noise_w: float, max_routes: int,
                          passes: int) -> list[tuple[Configuration, float]]:
    """Every candidate route combination's best configuration on ``gain``, best first."""
    return configurations_for(sub, gain, noise_w, session_routes(sub, gain, noise_w, max_routes), passes)


def session_routes(sub: Scenario, gain: np.ndarray, noise_w: float, max_routes: int
                   ) -> list[tuple[tuple[int, ...], ...]]:
    """Per session of ``sub``, its candidate routes on ``gain`` (empty: the session has none)."""
    src, dst = sub.session_endpoints()
    reach = in_radio_range(gain, dbm_to_w(sub.power_limits_dbm()[1]), noise_w)
    return [candidate_routes(reach, gain, int(src[k]), int(dst[k]), PLAN_MAX_HOPS, max_routes)
            for k in range(len(sub.sessions))]


def configurations_for(sub: Scenario, gain: np.ndarray, noise_w: float,
                       routes: list[tuple[tuple[int, ...], ...]], passes: int) -> list[tuple[Configuration, float]]:
    """The best configuration of every combination of ``routes`` (one set per session), best first."""
    if any(not r for r in routes):
        return []
    search = ConfigurationSearch(sub, gain, noise_w, "log_rate", tuple(DEFAULT_POWER_STEPS_DB), passes)
    found = [search.best_for(tuple(paths)) for paths in itertools.product(*routes)]
    found.sort(key=lambda item: -item[1])
    return found


def to_plan(sessions: tuple[int, ...], config: Configuration, value: float,
             positions_m: np.ndarray | None = None, active: tuple[int, ...] | None = None) -> Plan:
    """The plan of ``config`` for ``sessions`` (``value``: the search's Σ ln r over them); the ``active``
    sessions it leaves out count starved."""
    placed = None if positions_m is None else tuple(tuple(float(x) for x in row) for row in positions_m)
    active = sessions if active is None else active
    return Plan(sessions=sessions, paths=config.paths, sub_band=config.sub_band, tx_power_dbm=config.tx_power_dbm,
                rate_bps=config.rate_bps, predicted_utility=float(value) + starved_terms(len(active) - len(sessions)),
                positions_m=placed, active=active)


def _search(scenario: Scenario, gain: np.ndarray, noise_w: float, active: tuple[bool, ...]) -> Plan | None:
    on = tuple(s for s, flag in enumerate(active) if flag)
    routes = session_routes(planned_scenario(scenario, on), gain, noise_w, PLAN_MAX_ROUTES) if on else []
    # a session with no candidate route is left out (counted starved)
    sessions = tuple(s for s, found in zip(on, routes, strict=True) if found)
    if not sessions:
        return None
    sub = planned_scenario(scenario, sessions)
    found = configurations_for(sub, gain, noise_w, [r for r in routes if r], PLAN_PASSES)
    if not found or not np.isfinite(found[0][1]):
        return None
    return to_plan(sessions, *found[0], active=on)


__all__ = ["CLEAN_GOODPUT_FRACTION", "PLAN_MAX_HOPS", "PLAN_MAX_ROUTES", "Plan", "configurations_for", "links_clean",
           "plan_configuration", "plan_key", "planned_scenario", "predicted_utility", "ranked_configurations",
           "remembered", "session_routes", "starved_terms", "to_plan"]
