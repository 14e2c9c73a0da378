"""Relay layouts for SwarmControl's cross-layer plan: where the free relays could fly, and the best plan there.

The plan of `controllers.cross_layer_plan` holds every node where it is. Where the directive has
motion, `plan_motion` also tries layouts the relays could fly to, with the gains there predicted by a
log-distance fit to the flooded table (`controllers.gain_model`): every assignment of disjoint relay
sets to the sessions, each set spread evenly on its session's segment (`assignment_layouts`), and
random layouts as the true-world reference draws them.
"""

from __future__ import annotations

import hashlib
import itertools
import math

import numpy as np

from controllers.cross_layer_plan import (
    Plan,
    plan_key,
    planned_scenario,
    ranked_configurations,
    remembered,
    to_plan,
)
from controllers.gain_model import fit_log_distance, predict_gain
from decomposition.reference.true_world import DEFAULT_POWER_STEPS_DB, ConfigurationSearch
from swarm_env.scenario import Scenario
from swarm_env.scenarios.calibration import random_layouts

PLAN_CHAIN_RELAYS = (1, 2)  # relays per session in the assignment layouts
PLAN_REFINED_LAYOUTS = 4  # the best assignment layouts get the full route search
PLAN_RANDOM_LAYOUTS = 8  # and so do this many random layouts
PLAN_MOTION_ROUTES = 4  # candidate routes per session in the full search at a layout
EXACT_MATCHES = 50_000  # relay-to-slot matches tried one by one; beyond, nearest relay first


def _segment_slots(a: np.ndarray, b: np.ndarray, count: int) -> np.ndarray:
    return np.array([a + (b - a) * j / (count + 1) for j in range(1, count + 1)])


def _least_travel(pos: np.ndarray, relays: list[int], slots: np.ndarray) -> tuple[int, ...]:
    """The relays that fill ``slots`` (in slot order) with the least total flight: every match where
    there are at most ``EXACT_MATCHES`` of them, else each slot in turn takes the nearest free relay."""
    if math.perm(len(relays), len(slots)) <= EXACT_MATCHES:
        return min(itertools.permutations(relays, len(slots)),
                   key=lambda perm: float(np.sum(np.linalg.norm(pos[list(perm)] - slots, axis=1))))
    free, chosen = list(relays), []
    for slot in slots:
        nearest = min(free, key=lambda r: float(np.linalg.norm(pos[r] - slot)))
        chosen.append(nearest)
        free.remove(nearest)
    return tuple(chosen)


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
        best = _least_travel(pos, relays, flat)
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
    sessions = tuple(s for s, on in enumerate(active) if on)
    pos = np.asarray(positions_m, dtype=float)
    movable = np.array([nd.movable for nd in scenario.nodes])
    if not sessions or not movable.any() or not np.all(np.isfinite(pos)):
        return None
    measured = np.ones(len(pos), dtype=bool) if measured is None else np.asarray(measured, dtype=bool)
    key = ("motion", *plan_key(scenario, gain, noise_w, tuple(bool(a) for a in active)),
           hashlib.sha1(pos.tobytes()).hexdigest(), measured.tobytes(), int(seed))
    return remembered(key, lambda: _search_layouts(scenario, gain, pos, noise_w, sessions, seed, measured, movable))


def _search_layouts(scenario: Scenario, gain: np.ndarray, pos: np.ndarray, noise_w: float, sessions: tuple[int, ...],
                    seed: int, measured: np.ndarray, movable: np.ndarray) -> Plan | None:
    sub = planned_scenario(scenario, sessions)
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
            best = to_plan(sessions, scored[0][3], scored[0][0], positions_m=scored[0][2], active=sessions)
        layouts = [item[2] for item in scored[:PLAN_REFINED_LAYOUTS]]
        layouts += random_layouts(sub, PLAN_RANDOM_LAYOUTS, seed, positions_m=pos)
        for layout in layouts:
            found = ranked_configurations(sub, predicted_at(layout), noise_w, PLAN_MOTION_ROUTES, 1)
            if found and np.isfinite(found[0][1]) and (best is None or found[0][1] > best.predicted_utility):
                best = to_plan(sessions, *found[0], positions_m=layout, active=sessions)
    return best


__all__ = ["PLAN_CHAIN_RELAYS", "PLAN_MOTION_ROUTES", "PLAN_RANDOM_LAYOUTS", "PLAN_REFINED_LAYOUTS",
           "assignment_layouts", "plan_motion"]
