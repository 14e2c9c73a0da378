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
from dataclasses import dataclass, replace

import numpy as np

from decomposition.reference.true_world import DEFAULT_POWER_STEPS_DB, Configuration, ConfigurationSearch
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
    predicted_utility: float  # Σ ln(r / 1 kbit/s) the model predicts
    # where the free relays fly to (None: everyone holds); gains there are the fitted model's
    positions_m: tuple[tuple[float, float, float], ...] | None = None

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


def _key(scenario: Scenario, gain: np.ndarray, noise_w: float, active: tuple[bool, ...]) -> tuple:
    digest = hashlib.sha1(np.ascontiguousarray(gain, dtype=np.float64).tobytes()).hexdigest()
    return (id(scenario), scenario.name, digest, float(noise_w), active)


def plan_configuration(scenario: Scenario, gain: np.ndarray, noise_w: float,
                       active: tuple[bool, ...]) -> Plan | None:
    """The best joint configuration of the ``active`` sessions on ``gain`` (module docstring); None when
    some active session has no candidate route or no session is active."""
    key = _key(scenario, gain, noise_w, tuple(bool(a) for a in active))
    if key in _cache:
        _cache.move_to_end(key)
        return _cache[key]
    plan = _search(scenario, np.asarray(gain, dtype=float), float(noise_w), key[-1])
    _cache[key] = plan
    while len(_cache) > _CACHE_SIZE:
        _cache.popitem(last=False)
    return plan


def predicted_utility(scenario: Scenario, gain: np.ndarray, noise_w: float, plan: Plan) -> float:
    """What the model predicts for ``plan``'s routes, bands and powers on ``gain`` (exact rates)."""
    sub = _planned_scenario(scenario, plan.sessions)
    search = ConfigurationSearch(sub, np.asarray(gain, dtype=float), float(noise_w), "log_rate",
                                 tuple(DEFAULT_POWER_STEPS_DB), PLAN_PASSES)
    config = Configuration(paths=plan.paths, sub_band=plan.sub_band, tx_power_dbm=plan.tx_power_dbm,
                           rate_bps=plan.rate_bps)
    return float(search.predicted(config))


def links_clean(scenario: Scenario, gain: np.ndarray, noise_w: float, plan: Plan) -> bool:
    """Does every link of ``plan`` carry at least ``CLEAN_GOODPUT_FRACTION`` of the raw bit rate on
    ``gain``? (Then no relay position can raise what the plan delivers.)"""
    sub = _planned_scenario(scenario, plan.sessions)
    search = ConfigurationSearch(sub, np.asarray(gain, dtype=float), float(noise_w), "log_rate", (), 0)
    transmitters = sorted({i for p in plan.paths for i in p[:-1]})
    goodput = search.goodput(plan.paths, transmitters, np.array(plan.sub_band, dtype=np.int64),
                             np.array(plan.tx_power_dbm, dtype=float))
    floor = CLEAN_GOODPUT_FRACTION * scenario.channel.raw_bit_rate_bps
    return bool(goodput) and min(goodput.values()) >= floor


def _planned_scenario(scenario: Scenario, sessions: tuple[int, ...]) -> Scenario:
    if len(sessions) == len(scenario.sessions):
        return scenario
    return scenario.with_changes(sessions=tuple(scenario.sessions[s] for s in sessions))


def _ranked(sub: Scenario, gain: np.ndarray, noise_w: float, max_routes: int, passes: int
            ) -> list[tuple[Configuration, float]]:
    """Every candidate route combination's best configuration on ``gain``, best first."""
    src, dst = sub.session_endpoints()
    p_max = dbm_to_w(sub.power_limits_dbm()[1])
    reach = in_radio_range(gain, p_max, noise_w)
    routes = [candidate_routes(reach, gain, int(src[k]), int(dst[k]), PLAN_MAX_HOPS, max_routes)
              for k in range(len(sub.sessions))]
    if any(not r for r in routes):
        return []
    search = ConfigurationSearch(sub, gain, noise_w, "log_rate", tuple(DEFAULT_POWER_STEPS_DB), passes)
    found = [search.best_for(tuple(paths)) for paths in itertools.product(*routes)]
    found.sort(key=lambda item: -item[1])
    return found


def _as_plan(sessions: tuple[int, ...], config: Configuration, value: float,
             positions_m: np.ndarray | None = None) -> Plan:
    placed = None if positions_m is None else tuple(tuple(float(x) for x in row) for row in positions_m)
    return Plan(sessions=sessions, paths=config.paths, sub_band=config.sub_band, tx_power_dbm=config.tx_power_dbm,
                rate_bps=config.rate_bps, predicted_utility=float(value), positions_m=placed)


def _search(scenario: Scenario, gain: np.ndarray, noise_w: float, active: tuple[bool, ...]) -> Plan | None:
    sessions = tuple(s for s, on in enumerate(active) if on)
    if not sessions:
        return None
    found = _ranked(_planned_scenario(scenario, sessions), gain, noise_w, PLAN_MAX_ROUTES, PLAN_PASSES)
    if not found or not np.isfinite(found[0][1]):
        return None
    return _as_plan(sessions, *found[0])


PLAN_CHAIN_RELAYS = (1, 2)  # relays per session in the assignment layouts
PLAN_REFINED_LAYOUTS = 4  # the best assignment layouts get the full route search
PLAN_RANDOM_LAYOUTS = 8  # and so do this many random layouts
PLAN_MOTION_ROUTES = 4  # candidate routes per session in the full search at a layout


def _segment_slots(a: np.ndarray, b: np.ndarray, count: int) -> np.ndarray:
    return np.array([a + (b - a) * j / (count + 1) for j in range(1, count + 1)])


def assignment_layouts(sub: Scenario, positions_m: np.ndarray, movable: np.ndarray
                       ) -> list[tuple[np.ndarray, tuple[tuple[int, ...], ...]]]:
    """For every choice of how many free relays each session gets (``PLAN_CHAIN_RELAYS``, disjoint),
    the relays spread evenly on their session's source→destination segment, the slots filled by the
    relays that fly least in total (one layout per choice: the same geometry with relays swapped would
    only fly further); the other nodes stay. Returns (layout, the chain routes) pairs."""
    pos = np.asarray(positions_m, dtype=float)
    src, dst = sub.session_endpoints()
    ends = {int(i) for i in src} | {int(i) for i in dst}
    relays = [int(i) for i in np.flatnonzero(movable) if int(i) not in ends]
    out: list[tuple[np.ndarray, tuple[tuple[int, ...], ...]]] = []
    for counts in itertools.product(PLAN_CHAIN_RELAYS, repeat=len(src)):
        if sum(counts) > len(relays):
            continue
        slots = [_segment_slots(pos[src[k]], pos[dst[k]], c) for k, c in enumerate(counts)]
        flat = np.concatenate(slots)
        best = min(itertools.permutations(relays, len(flat)),
                   key=lambda perm: float(np.sum(np.linalg.norm(pos[list(perm)] - flat, axis=1))))
        layout = pos.copy()
        layout[list(best)] = flat
        paths, at = [], 0
        for k, c in enumerate(counts):
            paths.append((int(src[k]), *best[at:at + c], int(dst[k])))
            at += c
        out.append((layout, tuple(paths)))
    return out


def plan_motion(scenario: Scenario, gain: np.ndarray, positions_m: np.ndarray, noise_w: float,
                active: tuple[bool, ...], seed: int, measured: np.ndarray | None = None) -> Plan | None:
    """The best configuration with the free relays flown to another layout, the gains there predicted
    by the log-distance fit to the table (`controllers.gain_model`); None without a fit or a
    configuration that decodes. Layouts: every `assignment_layouts` one, scored on its chain routes;
    then the ``PLAN_REFINED_LAYOUTS`` best of them and ``PLAN_RANDOM_LAYOUTS`` random ones
    (`swarm_env.scenarios.calibration.random_layouts`, as the true-world reference draws them) with
    the full search over ``PLAN_MOTION_ROUTES`` candidate routes per session.

    ``measured``: (N,) whose rows the table holds (default all); the pairs of the others are the fit's
    mean at ``positions_m`` (a node no one hears still has a configured place)."""
    from controllers.gain_model import fit_log_distance, predict_gain
    from swarm_env.scenarios.calibration import random_layouts

    sessions = tuple(s for s, on in enumerate(active) if on)
    pos = np.asarray(positions_m, dtype=float)
    movable = np.array([nd.movable for nd in scenario.nodes])
    if not sessions or not movable.any() or not np.all(np.isfinite(pos)):
        return None
    measured = np.ones(len(pos), dtype=bool) if measured is None else np.asarray(measured, dtype=bool)
    key = ("motion", *_key(scenario, gain, noise_w, tuple(bool(a) for a in active)),
           hashlib.sha1(pos.tobytes()).hexdigest(), measured.tobytes(), int(seed))
    if key in _cache:
        _cache.move_to_end(key)
        return _cache[key]
    sub = _planned_scenario(scenario, sessions)
    fit = fit_log_distance(gain, pos, scenario.channel.reference_distance_m)
    best: Plan | None = None
    if fit is not None:
        def predicted_at(layout: np.ndarray) -> np.ndarray:
            moved = (movable & np.any(np.abs(layout - pos) > 1e-9, axis=1)) | ~measured
            return predict_gain(fit, gain, pos, layout, moved)

        scored = []
        for layout, paths in assignment_layouts(sub, pos, movable):
            search = ConfigurationSearch(sub, predicted_at(layout), noise_w, "log_rate",
                                         tuple(DEFAULT_POWER_STEPS_DB), 1)
            config, value = search.best_for(paths)
            scored.append((value, len(scored), layout, config))
        scored.sort(key=lambda item: (-item[0], item[1]))
        if scored and np.isfinite(scored[0][0]):
            best = _as_plan(sessions, scored[0][3], scored[0][0], positions_m=scored[0][2])
        layouts = [item[2] for item in scored[:PLAN_REFINED_LAYOUTS]]
        layouts += random_layouts(sub, PLAN_RANDOM_LAYOUTS, seed, positions_m=pos)
        for layout in layouts:
            found = _ranked(sub, predicted_at(layout), noise_w, PLAN_MOTION_ROUTES, 1)
            if found and np.isfinite(found[0][1]) and (best is None or found[0][1] > best.predicted_utility):
                best = _as_plan(sessions, *found[0], positions_m=layout)
    _cache[key] = best
    while len(_cache) > _CACHE_SIZE:
        _cache.popitem(last=False)
    return best


PLAN_EPOCH_STEPS = 10  # one own gain row per 10 periods
PLAN_FIRST_CLOSE_STEP = 5  # rows close at periods 5, 15, 25, ...; plans follow PLAN_LAG_STEPS later
PLAN_LAG_STEPS = 5  # plan an epoch 5 periods after it closed: its rows have crossed the network
PLAN_REPLAN_DB = 1.0  # an epoch whose gains all moved less than this keeps the plan without a search
PLAN_SWITCH_NATS = 0.05  # adopt a new plan only when it predicts this much more Σ ln r than the current one
PLAN_MOVE_NATS = 0.5  # fly only for this much more than holding predicts (the fitted gains are a model)
PLAN_TRAVEL_EPOCHS = 3  # a flight not over after this many epochs counts as over
ARRIVED_M = 0.5
PLAN_MAX_NODES = 16  # the flooded table is N + N·(3 + N) floats per message


def fill_unheard(gain: np.ndarray, positions_m: np.ndarray, known: np.ndarray, noise_w: float,
                 reference_distance_m: float, p_max_w: float) -> np.ndarray:
    """The pairs of known nodes that neither end hears, filled with the log-distance fit's mean capped
    at the weakest gain a node hears (0 dB SNR at p_max): unheard is not silent, and an interferer
    below the noise still adds to it."""
    from controllers.gain_model import fit_log_distance

    out = np.array(gain, dtype=float)
    both = known[:, None] & known[None, :]
    np.fill_diagonal(both, False)
    unheard = both & (out <= 0.0)
    fit = fit_log_distance(out, positions_m, reference_distance_m)
    if fit is None or not unheard.any():
        return out
    d = np.linalg.norm(positions_m[:, None, :] - positions_m[None, :, :], axis=-1)
    mean = 10.0 ** (fit.gain_db(d) / 10.0)
    out[unheard] = np.minimum(mean, noise_w / p_max_w)[unheard]
    return out


def _same_gains(before: np.ndarray, now: np.ndarray, noise_w: float) -> bool:
    """Within ``PLAN_REPLAN_DB`` on every pair that one of the two tables puts above the noise at
    1 W (the pairs that can matter to a link), and no pair appeared or vanished."""
    if before.shape != now.shape or not np.array_equal(before > 0.0, now > 0.0):
        return False
    relevant = (np.maximum(before, now) > noise_w) & (before > 0.0)
    if not relevant.any():
        return True
    change = np.abs(10.0 * np.log10(now[relevant] / before[relevant]))
    return bool(np.max(change) <= PLAN_REPLAN_DB)


class CrossLayerPlanner:
    """One node's side of the plan: its link-state table, the epoch schedule and the plan in force.

    Every ``PLAN_EPOCH_STEPS`` periods each node closes its own row; ``PLAN_LAG_STEPS`` later it
    plans on that epoch's table, with the nodes whose row it lacks left out (a failed node, or a row
    lost on the way): the best holding configuration and, where ``motion`` (the directive optimizes
    motion and some node may fly), the best flying one, taken when it predicts ``PLAN_MOVE_NATS``
    more. It keeps the plan in force unless the new one predicts ``PLAN_SWITCH_NATS`` more on the
    new table, or the set of active sessions changed; a flight in progress is kept until the relays
    are within ``ARRIVED_M`` of their targets (or ``PLAN_TRAVEL_EPOCHS`` epochs have passed).
    """

    def __init__(self, scenario: Scenario, num_nodes: int, me: int, offset: int, *, motion: bool = False) -> None:
        from controllers.link_state import LinkStateTable, block_size

        self.scenario = scenario
        self.table = LinkStateTable(num_nodes, me)
        self.offset = int(offset)  # where the block starts in the message
        self.size = block_size(num_nodes)
        self.motion = bool(motion) and any(nd.movable for nd in scenario.nodes)
        self.plan: Plan | None = None
        self.planned_epochs: list[int] = []
        self._flight_epoch: int | None = None  # the epoch a flying plan was adopted in
        self._planned_on: np.ndarray | None = None  # the gain table of the last search
        # every link of the holding plan in force carries the raw bit rate: moving cannot add anything
        self.links_clean = False

    @property
    def message_end(self) -> int:
        return self.offset + self.size

    def observe(self, step: int, gain_w: dict[int, float], position_m: np.ndarray, raw_messages: list[np.ndarray],
                noise_w: float, active: tuple[bool, ...]) -> None:
        """One period: measure, merge the neighbours' blocks, close the epoch or plan when due."""
        self.table.measure(gain_w)
        for values in raw_messages:
            self.table.merge(np.asarray(values, dtype=float)[self.offset:self.message_end])
        phase = step - PLAN_FIRST_CLOSE_STEP
        if phase >= 0 and phase % PLAN_EPOCH_STEPS == 0:
            self.table.close_epoch(phase // PLAN_EPOCH_STEPS, position_m)
        if phase >= PLAN_LAG_STEPS and phase % PLAN_EPOCH_STEPS == PLAN_LAG_STEPS:
            self._replan(phase // PLAN_EPOCH_STEPS, noise_w, active)

    def block(self) -> np.ndarray:
        return self.table.encode()

    def _flying(self, epoch: int, positions: np.ndarray) -> bool:
        """Is a flight of the plan in force still under way?"""
        plan = self.plan
        if plan is None or plan.positions_m is None or self._flight_epoch is None:
            return False
        if epoch - self._flight_epoch >= PLAN_TRAVEL_EPOCHS:
            return False
        movable = np.array([nd.movable for nd in self.scenario.nodes])
        gap = np.linalg.norm(np.asarray(plan.positions_m)[movable] - positions[movable], axis=1)
        return not bool(np.all(gap <= ARRIVED_M))

    def _replan(self, epoch: int, noise_w: float, active: tuple[bool, ...]) -> None:
        known = self.table.known(epoch)
        if not known[self.table.me]:
            return
        positions = self.table.positions(epoch)
        configured = self.scenario.initial_positions_m()
        fixed = np.array([not nd.movable for nd in self.scenario.nodes])
        # a node that holds still is where the mission put it, even if its row did not arrive
        positions[~known & fixed] = configured[~known & fixed]
        gain = fill_unheard(self.table.gain(epoch), positions, known, noise_w,
                            self.scenario.channel.reference_distance_m,
                            float(np.max(dbm_to_w(self.scenario.power_limits_dbm()[1]))))
        gain[~known, :] = 0.0  # a node without a row of this epoch is not planned with
        gain[:, ~known] = 0.0
        self.planned_epochs.append(epoch)
        current = self.plan
        sessions = tuple(s for s, on in enumerate(active) if on)
        if current is not None and current.sessions == sessions and self._flying(epoch, positions):
            return
        if (current is not None and current.sessions == sessions and current.positions_m is None
                and self._planned_on is not None and _same_gains(self._planned_on, gain, noise_w)):
            return  # nothing the plan depends on has moved: the search would find the same plan
        self._planned_on = gain
        new = plan_configuration(self.scenario, gain, noise_w, active)
        if self.motion and np.all(known | fixed):
            flown = plan_motion(self.scenario, gain, positions, noise_w, active, seed=epoch, measured=known)
            hold_value = new.predicted_utility if new is not None else -math.inf
            if flown is not None and flown.predicted_utility > hold_value + PLAN_MOVE_NATS:
                new = flown
        if new is None:
            return
        held_now = current is not None and current.sessions == new.sessions
        if held_now and current.positions_m is not None:  # the flight is over: the plan holds where it is
            current = replace(current, positions_m=None)
        if not held_now or new.predicted_utility > predicted_utility(self.scenario, gain, noise_w,
                                                                     current) + PLAN_SWITCH_NATS:
            self.plan = new
            self._flight_epoch = epoch if new.positions_m is not None else None
        else:
            self.plan = current
        self.links_clean = self.plan.positions_m is None and links_clean(self.scenario, gain, noise_w, self.plan)


__all__ = ["PLAN_MAX_HOPS", "PLAN_MAX_ROUTES", "CrossLayerPlanner", "Plan", "plan_configuration", "plan_motion",
           "predicted_utility"]
