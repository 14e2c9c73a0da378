"""One node's side of SwarmControl's cross-layer plan: its link-state table, the epoch schedule, the plan in force.

`controllers.link_state` floods the gains, `controllers.cross_layer_plan` and
`controllers.relay_layouts` search; this module decides when a node closes its row, when it plans,
which nodes it plans with, and when a new plan replaces the one in force.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from controllers.cross_layer_plan import Plan, links_clean, plan_configuration, predicted_utility
from controllers.gain_model import fit_log_distance
from controllers.link_state import LinkStateTable, block_size
from controllers.relay_layouts import plan_motion
from swarm_env.scenario import Scenario
from swarm_env.units import dbm_to_w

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
        self.scenario = scenario
        self.table = LinkStateTable(num_nodes, me)
        self.offset = int(offset)  # where the block starts in the message
        self.size = block_size(num_nodes)
        self.movable = np.array([nd.movable for nd in scenario.nodes])
        self.motion = bool(motion) and bool(self.movable.any())
        self.plan: Plan | None = None
        self.planned_epochs: list[int] = []
        self._flight_epoch: int | None = None  # the epoch a flying plan was adopted in
        self._planned_on: np.ndarray | None = None  # the gain table of the last search
        # the holding plan in force serves every session on links at CLEAN_GOODPUT_FRACTION of the raw rate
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
        gap = np.linalg.norm(np.asarray(plan.positions_m)[self.movable] - positions[self.movable], axis=1)
        return not bool(np.all(gap <= ARRIVED_M))

    def _replan(self, epoch: int, noise_w: float, active: tuple[bool, ...]) -> None:
        known = self.table.known(epoch)
        if not known[self.table.me]:
            return
        positions = self.table.positions(epoch)
        configured = self.scenario.initial_positions_m()
        fixed = ~self.movable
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
        if current is not None and current.active == sessions and self._flying(epoch, positions):
            return
        if (current is not None and current.active == sessions and current.positions_m is None
                and self._planned_on is not None and _same_gains(self._planned_on, gain, noise_w)):
            return  # nothing the plan depends on has moved: the search would find the same plan
        self._planned_on = gain
        new = plan_configuration(self.scenario, gain, noise_w, active)
        if self.motion and np.all(known | fixed):
            flown = plan_motion(self.scenario, gain, positions, noise_w, active, seed=epoch, measured=known)
            hold_value = new.predicted_utility if new is not None else -math.inf
            if flown is not None and flown.predicted_utility > hold_value + PLAN_MOVE_NATS:
                new = flown
        if new is not None and self.motion and new.positions_m is None and new.sessions != new.active:
            # with motion, a holding plan that starves a session is not taken: the per-node steps and the
            # relays' motion step look for its route (taking it made s6_fdm's end state hang on 2 cm of
            # start position)
            new = None
        if new is None:
            return
        held_now = current is not None and current.active == new.active
        if held_now and current.positions_m is not None:  # the flight is over: the plan holds where it is
            current = replace(current, positions_m=None)
        if not held_now or new.predicted_utility > predicted_utility(self.scenario, gain, noise_w,
                                                                     current) + PLAN_SWITCH_NATS:
            self.plan = new
            self._flight_epoch = epoch if new.positions_m is not None else None
        else:
            self.plan = current
        # a plan that leaves a session starved leaves the relays' motion step to find it a route
        self.links_clean = (self.plan.positions_m is None and self.plan.sessions == self.plan.active
                            and links_clean(self.scenario, gain, noise_w, self.plan))


__all__ = ["ARRIVED_M", "PLAN_EPOCH_STEPS", "PLAN_FIRST_CLOSE_STEP", "PLAN_LAG_STEPS", "PLAN_MAX_NODES",
           "PLAN_MOVE_NATS", "PLAN_REPLAN_DB", "PLAN_SWITCH_NATS", "PLAN_TRAVEL_EPOCHS", "CrossLayerPlanner",
           "fill_unheard"]
