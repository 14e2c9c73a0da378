"""The simulation core behind the PettingZoo API: flight, radio, network and messages, one period a step.

One `step` is one control period Δt of the scenario:

1. the agents' commands set tx powers, next hops, controller-set source rates and motion setpoints;
2. the flight backend integrates Δt (physics sub-steps inside);
3. the radio model evaluates gains, SINR and GMSK goodput at the new positions;
4. the fluid data plane moves traffic along the routes over the goodput matrix;
5. AIMD updates the rates of sessions no controller drives; messages are delivered.

Who is on the air depends on the scenario's MAC (``channel.mac``, MATH.md §2):

* ``"fdm"`` (the paper's): every radio with traffic — a transmitter on an active session's working
  path, or a node holding queued bits it can forward — transmits on its sub-band all period (GMSK
  bursts back to back, no carrier sense), and every co-band transmitter interferes with every link,
  as in the paper's eq. (1). The sub-bands come from the channel plan (`swarm_env.network.channels`),
  which never gives two in-links of one receiver one sub-band. Goodput is deterministic given powers,
  positions and routes.
* ``"random_access"``: radios attempt for a fraction of the period (their airtime), independently; on
  links that carry traffic the goodput is the expectation over which interferers are on the air
  (`swarm_env.radio.collisions`), made consistent with the data plane's airtimes by damped
  fixed-point passes, and each radio's attempts are capped by collision-driven backoff
  (`swarm_env.network.mac`). A radio with a backlog keeps attempting even when its own link delivers
  nothing (it cannot tell a dead link from a busy one): it takes the airtime its cap leaves, is on
  the air and interferes for that time, and, none of its attempts getting through, backs off to the
  floor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm_env.compiled import warm_up
from swarm_env.environment.actions import MOTION_HOVER, MOTION_POSITION, MOTION_VELOCITY, Commands
from swarm_env.environment.config import FDM_CONTROL_RANGE_SNR_DB, EnvConfig
from swarm_env.environment.observations import ViewInputs
from swarm_env.environment.rewards import objective_value
from swarm_env.environment.snapshot import Snapshot
from swarm_env.flight import FlightConfig, FlightSetpoints, make_flight_backend
from swarm_env.messages import MessageChannel
from swarm_env.network import (
    AimdParams,
    advance_flow,
    min_hop_routes,
    next_source_rates,
    routable_mask,
    trace_path,
)
from swarm_env.network.channels import scenario_sub_bands
from swarm_env.network.flow import MIN_LINK_RATE_BPS
from swarm_env.network.mac import backoff_cap
from swarm_env.radio.collisions import expected_goodput_from_terms, link_interference_terms_w, link_signal_w
from swarm_env.radio.gmsk import gmsk_goodput_bps
from swarm_env.radio.model import RadioModel
from swarm_env.radio.noise import noise_w as effective_noise_w
from swarm_env.radio.range import in_radio_range
from swarm_env.scenario import Scenario
from swarm_env.units import dbm_to_w

# the data plane needs at least one sub-step per hop to cross the network within a period
FLOW_SUBSTEPS = 3
AIRTIME_FIXED_POINT_PASSES = 3
AIRTIME_TOLERANCE = 0.01  # stop the passes once the airtimes move less than this


@dataclass
class _GoodputPlan:
    """What `SwarmWorld._link_goodput` computes once per radio evaluation and routing table."""

    radio_state: object
    routes: np.ndarray  # the routing table and queues it was built for (identity)
    queues: np.ndarray
    failed: np.ndarray
    goodput: np.ndarray  # (N, N), route links rewritten by every call
    links: np.ndarray  # (L, 2) the routes' links, sorted
    terms: np.ndarray  # (L, N) interference terms while each node transmits
    signal_w: np.ndarray  # (L,)
    dead: np.ndarray  # (L,) links with a failed end
    possible: np.ndarray  # (N,) each transmitter's interference-free goodput over its route links


def world_flight_config(scenario: Scenario, physics_hz: float) -> FlightConfig:
    """The flight backend's configuration for a scenario's nodes and limits."""
    sc = scenario
    return FlightConfig(
        bounds_min_m=np.asarray(sc.bounds.min_m, dtype=float),
        bounds_max_m=np.asarray(sc.bounds.max_m, dtype=float),
        hold=np.array([nd.hold for nd in sc.nodes], dtype=bool),
        static=np.array([nd.static for nd in sc.nodes], dtype=bool),
        max_speed_mps=sc.flight.max_speed_mps,
        max_accel_mps2=sc.flight.max_accel_mps2,
        min_separation_m=sc.flight.min_separation_m,
        physics_hz=physics_hz,
    )


def jittered_start_positions(scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
    """The scenario's start positions with each aircraft's placement error (``flight.start_jitter_m``),
    kept inside the bounds; ground nodes are surveyed, so they start exactly where stated."""
    pos = scenario.initial_positions_m()
    sigma = scenario.flight.start_jitter_m
    if sigma > 0:
        jitter = rng.normal(0.0, sigma, pos.shape)
        jitter[np.array([nd.static for nd in scenario.nodes], dtype=bool)] = 0.0
        lo = np.asarray(scenario.bounds.min_m, dtype=float)
        hi = np.asarray(scenario.bounds.max_m, dtype=float)
        pos = np.clip(pos + jitter, lo, hi)
    return pos


def measured_reading(values: np.ndarray, sigma_db: float, rng: np.random.Generator) -> np.ndarray:
    """What a node's radio reports: the true values times a log-normal reading error
    (``channel.measurement_noise_db``), drawn once per evaluation."""
    if sigma_db <= 0:
        return values
    return np.asarray(values) * 10.0 ** (rng.normal(0.0, sigma_db, np.shape(values)) / 10.0)


def motion_setpoints(motion_mode: np.ndarray, position_m: np.ndarray, velocity_mps: np.ndarray,
                     pinned: np.ndarray, previous_mode: np.ndarray, hover_target_m: np.ndarray,
                     positions_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(motion modes, flight modes 0 velocity / 1 position, setpoint values) from the commanded
    motion; ``pinned`` nodes (fixed or failed) hover. A node that starts hovering holds where it is:
    ``hover_target_m`` is updated in place. Leading axes (a batch of worlds) are allowed."""
    mode = np.array(motion_mode, copy=True)
    mode[np.asarray(pinned, dtype=bool)] = MOTION_HOVER
    starts_hover = (mode == MOTION_HOVER) & (previous_mode != MOTION_HOVER)
    hover_target_m[starts_hover] = positions_m[starts_hover]
    value = hover_target_m.copy()
    value[mode == MOTION_POSITION] = position_m[mode == MOTION_POSITION]
    value[mode == MOTION_VELOCITY] = velocity_mps[mode == MOTION_VELOCITY]
    flight_mode = np.where(mode == MOTION_VELOCITY, 0, 1).astype(np.int8)
    return mode, flight_mode, value


class ScenarioFacts:
    """The fixed facts of a scenario a world reads every step (shared by `SwarmWorld` and the
    batched world): sizes, session ends, power and rate limits, roles, which nodes may move."""

    def __init__(self, scenario: Scenario, config: EnvConfig) -> None:
        warm_up()  # the compiled kernels loaded now, not in a period that has a deadline
        self.scenario = sc = scenario
        self.config = config
        self.n = sc.num_nodes
        self.num_sessions = len(sc.sessions)
        self.sources, self.destinations = sc.session_endpoints()
        self.p_min_dbm, self.p_max_dbm = sc.power_limits_dbm()
        self.p_max_w = dbm_to_w(self.p_max_dbm)
        self.roles = tuple(nd.role for nd in sc.nodes)
        self.fixed = np.array([not nd.movable for nd in sc.nodes], dtype=bool)
        self.static = np.array([nd.static for nd in sc.nodes], dtype=bool)
        self.min_rate_bps = np.array([s.min_rate_bps for s in sc.sessions], dtype=float)
        self.max_rate_bps = np.array([s.max_rate_bps for s in sc.sessions], dtype=float)
        self.noise_w = float(effective_noise_w(sc.channel))
        self.fdm = sc.channel.mac == "fdm"


class SwarmWorld(ScenarioFacts):
    """The true state of the swarm and the rules that advance it (no Gym/PettingZoo API here)."""

    def __init__(self, scenario: Scenario, config: EnvConfig) -> None:
        super().__init__(scenario, config)
        sc = scenario
        self.flight = make_flight_backend(config.physics, world_flight_config(sc, config.resolved_physics_hz))
        mins, maxs, loss = sc.obstacle_arrays()
        self.radio = RadioModel(sc.channel, mins, maxs, loss)
        self.messages = MessageChannel(self.n, config.message_size, config.message_loss, config.message_delay_steps)
        self.aimd = AimdParams(
            increase_bps=sc.network.aimd_increase_bps, decrease_factor=sc.network.aimd_decrease_factor,
            min_rate_bps=tuple(self.min_rate_bps), max_rate_bps=tuple(self.max_rate_bps),
        )

    # --- episode control ------------------------------------------------------------------
    def reset(self, seed: int | None) -> None:
        seq = np.random.SeedSequence(seed)
        flight_seq, radio_seq, fading_seq, message_seq, placement_seq, measure_seq = seq.spawn(6)
        self.step_count = 0
        self.time_s = 0.0
        self.failed = np.zeros(self.n, dtype=bool)
        self.mac_cap = np.ones(self.n)  # each radio's attempt limit (swarm_env.network.mac)
        self.collision_success = np.ones(self.n)
        self._paths_of: np.ndarray | None = None  # the next-hop table self._paths was traced from
        self._paths: tuple[tuple[int, ...] | None, ...] = ()
        self._plan: _GoodputPlan | None = None
        self.fading_rng = np.random.default_rng(fading_seq)
        self.measure_rng = np.random.default_rng(measure_seq)
        state = self.flight.reset(jittered_start_positions(self.scenario, np.random.default_rng(placement_seq)),
                                  np.random.default_rng(flight_seq))
        self.radio.reset(self.n, np.random.default_rng(radio_seq))
        self.messages.reset(np.random.default_rng(message_seq))
        self.positions_m = state.positions_m.copy()
        self.velocities_mps = state.velocities_mps.copy()
        self.hover_target_m = self.positions_m.copy()
        self.motion_mode = np.full(self.n, MOTION_HOVER)
        self.tx_power_dbm = self.p_max_dbm.copy()  # radios start at full power, as WNOS and most SDR set-ups
        self.session_active = self._active_sessions(0.0)
        gain = self.radio.gain(self.positions_m)
        self.in_range = self._reachable(gain)
        self.next_hop = min_hop_routes(self.in_range, self.destinations)
        # the rate each source would send at next period if no controller sets one (AIMD's state)
        self.aimd_rate_bps = np.clip(np.full(self.num_sessions, self.scenario.network.initial_rate_bps),
                                     self.min_rate_bps, self.max_rate_bps)
        self.source_rate_bps = self.aimd_rate_bps.copy()
        self.queues_bits = np.zeros((self.num_sessions, self.n))
        self.throughput_bps = np.zeros(self.num_sessions)
        self.forwarded_bps = np.zeros((self.num_sessions, self.n))
        self.dropped_bps = np.zeros((self.num_sessions, self.n))
        # before any traffic has flowed, count every node on an active route as transmitting
        self.airtime = self._route_members_transmitting()
        self.on_air = self.airtime.copy()
        self.requested_sub_band = np.full(self.n, -1, dtype=np.int64)
        self.inbox = self.messages.inbox()
        self._evaluate_radio()

    def step(self, commands: Commands) -> None:
        sc = self.scenario
        dt = sc.control_period_s
        self.session_active = self._active_sessions(self.time_s)
        self.tx_power_dbm = np.clip(commands.tx_power_dbm, self.p_min_dbm, self.p_max_dbm)
        next_hop = commands.next_hop.copy()
        next_hop[np.arange(self.num_sessions), self.destinations] = -1
        next_hop[:, self.failed] = -1
        self.next_hop = next_hop
        controller_rates = np.clip(commands.source_rate_bps, self.min_rate_bps, self.max_rate_bps)
        self.source_rate_bps = np.where(commands.set_rate, controller_rates, self.aimd_rate_bps)
        if commands.sub_band is not None:
            self.requested_sub_band = np.asarray(commands.sub_band, dtype=np.int64).copy()
        self.flight.apply(self._setpoints(commands))
        state = self.flight.advance(dt)
        self.positions_m = state.positions_m.copy()
        self.velocities_mps = state.velocities_mps.copy()
        if self.fdm:
            self.on_air = self._with_traffic()
        self._evaluate_radio()
        offered = np.where(self.session_active, self.source_rate_bps, 0.0)
        flow = self._advance_fdm(offered) if self.fdm else self._advance_random_access(offered)
        self.queues_bits = np.array(flow.queues_bits)
        self.throughput_bps = np.array(flow.throughput_bps)
        self.forwarded_bps = flow.transmitted_bits / dt
        self.dropped_bps = flow.dropped_bits / dt
        self.airtime = np.array(flow.airtime)
        if not self.fdm:
            self.on_air = self.airtime.copy()
            self.mac_cap = backoff_cap(self.mac_cap, self.collision_success, self.on_air > 0)
        self.aimd_rate_bps = next_source_rates(self.source_rate_bps, flow, self.sources, self.aimd)
        self.in_range = self._reachable(self.radio_state.gain)
        self.messages.send(commands.messages, self._control_reach(self.radio_state.gain))
        self.inbox = self.messages.advance()
        self.step_count += 1
        self.time_s = self.step_count * dt

    def _flow(self, offered: np.ndarray, airtime_cap: np.ndarray | None) -> object:
        longest = max((len(p) - 1 for p in self.paths() if p), default=1)
        return advance_flow(
            self.queues_bits, self.next_hop, self.link_goodput_bps, offered, self.sources,
            self.destinations, self.session_active, self.scenario.network.buffer_bits,
            self.scenario.control_period_s, n_substeps=max(FLOW_SUBSTEPS, longest + 1), airtime_cap=airtime_cap,
            attempt_dead_links=not self.fdm,
        )

    def _advance_fdm(self, offered: np.ndarray) -> object:
        """FDM: who is on the air does not depend on the goodputs, so one data-plane pass is exact."""
        return self._flow(offered, None)

    def _advance_random_access(self, offered: np.ndarray) -> object:
        """Random access: collisions this period depend on this period's airtimes, which depend on the
        goodputs; a few damped fixed-point passes make the two consistent (one pass with last period's
        airtimes makes the shared band oscillate between all-on and all-off)."""
        activity = self.on_air
        for fixed_point_pass in range(AIRTIME_FIXED_POINT_PASSES):
            flow = self._flow(offered, self.mac_cap)
            airtime = np.asarray(flow.airtime)
            if fixed_point_pass + 1 == AIRTIME_FIXED_POINT_PASSES or np.max(
                np.abs(airtime - activity), initial=0.0
            ) <= AIRTIME_TOLERANCE:
                break
            activity = 0.5 * (activity + airtime)
            self.link_goodput_bps = self._link_goodput(activity)
        return flow

    def _backlogged(self, queues_bits: np.ndarray | None = None) -> np.ndarray:
        """(N,) bool: the node holds bits of a session whose working path runs through it."""
        queues = self.queues_bits if queues_bits is None else np.asarray(queues_bits)
        out = np.zeros(self.n, dtype=bool)
        for s, path in enumerate(self.paths()):
            if path:
                members = np.array(path[:-1], dtype=np.int64)
                out[members[queues[s, members] > 0]] = True
        return out & ~self.failed

    def _with_traffic(self) -> np.ndarray:
        """FDM's on-air set as 0/1 per node: transmitters on an active session's working path, and
        nodes holding queued bits they can forward."""
        on = self._route_members_transmitting() > 0
        return np.where((on | self._backlogged()) & ~self.failed, 1.0, 0.0)

    def close(self) -> None:
        self.flight.close()
        self.radio.close()

    # --- pieces ---------------------------------------------------------------------------
    def fail(self, index: int) -> None:
        """Node ``index`` is out from now on: silent, forwards nothing, its queued bits are lost."""
        self.failed[index] = True
        self.queues_bits[:, index] = 0.0
        self.airtime[index] = 0.0
        self.on_air[index] = 0.0
        self.hover_target_m[index] = self.positions_m[index]

    def _measured(self, values: np.ndarray) -> np.ndarray:
        return measured_reading(values, self.scenario.channel.measurement_noise_db, self.measure_rng)

    def _active_sessions(self, time_s: float) -> np.ndarray:
        scheduled = np.array([s.active_at(time_s) for s in self.scenario.sessions], dtype=bool)
        return scheduled & ~self.failed[self.sources] & ~self.failed[self.destinations]

    def _reachable(self, gain: np.ndarray) -> np.ndarray:
        """Radio range: [i, k] when k decodes i at i's maximum power above `neighbor_snr_db`."""
        reach = in_radio_range(gain, self.p_max_w, self.noise_w, self.config.neighbor_snr_db)
        reach[self.failed, :] = False
        reach[:, self.failed] = False
        return reach

    def _control_reach(self, gain: np.ndarray) -> np.ndarray:
        """Who hears whose messages: the config's control range when set, else 0 dB in the FDM world
        and the radio range under random access."""
        level = self.config.control_range_snr_db
        if level is None and self.fdm:
            level = FDM_CONTROL_RANGE_SNR_DB
        if level is None:
            return self.in_range
        reach = in_radio_range(gain, self.p_max_w, self.noise_w, level)
        reach[self.failed, :] = False
        reach[:, self.failed] = False
        return reach

    def _route_members_transmitting(self) -> np.ndarray:
        airtime = np.zeros(self.n)
        for active, path in zip(self.session_active, self.paths(), strict=True):
            if active and path:
                airtime[list(path[:-1])] = 1.0
        return airtime

    def _channels(self) -> np.ndarray:
        # hop_indices from the traced paths (the same trace), so the table is followed once
        index = np.full(self.next_hop.shape, -1, dtype=np.int64)
        for s, path in enumerate(self.paths()):
            if path is not None:
                index[s, list(path)] = np.arange(len(path))
        self.hop_index = index
        return scenario_sub_bands(self.scenario, self.next_hop, self.requested_sub_band, hop_index=index)

    def _evaluate_radio(self) -> None:
        self.channel = self._channels()
        self.tx_power_w = np.where(self.failed, 0.0, dbm_to_w(self.tx_power_dbm))
        self.radio_state = self.radio.evaluate(
            self.positions_m, self.tx_power_w, self.on_air, self.channel, rng=self.fading_rng,
        )
        active_power = self.tx_power_w * self.on_air
        self.received_interference_w = active_power @ self.radio_state.gain
        self.link_goodput_bps = self._link_goodput(self.on_air)
        rs = self.radio_state
        self.measured_gain = self._measured(rs.gain)
        self.measured_sinr = self._measured(rs.sinr)
        self.measured_interference_w = self._measured(self.received_interference_w)

    def _link_goodput(self, activity: np.ndarray) -> np.ndarray:
        """The goodput matrix the data plane uses: collision-averaged on the links of every route
        (a stopped session's route still drains its queued bits) and, under random access, on the
        links of queues held off the routes. Also records, per transmitter, the fraction of its
        interference-free goodput its links kept (the MAC's collision measure).

        What does not depend on ``activity`` (those links, their interference terms and signals,
        the matrix off them) is worked out once per radio evaluation; the airtime passes of a period
        then only rewrite those links of that one matrix."""
        plan = self._goodput_plan()
        goodput = plan.goodput
        self.collision_success = np.ones(self.n)
        if plan.links.shape[0]:
            tx, rx = plan.links[:, 0], plan.links[:, 1]
            expected = expected_goodput_from_terms(plan.terms, plan.signal_w, activity, self.radio_state.noise_w,
                                                   self.scenario.channel)
            expected[plan.dead] = 0.0
            goodput[tx, rx] = expected
            # a link below the data plane's cut-off carries nothing: none of its attempts count as kept
            kept = np.bincount(tx, weights=np.where(expected >= MIN_LINK_RATE_BPS, expected, 0.0), minlength=self.n)
            possible = plan.possible
            # a transmitter whose links deliver nothing even alone gets no acknowledgement either: like
            # exponential backoff, the MAC counts its attempts as failed (it cannot tell why they failed)
            sends = np.bincount(tx, minlength=self.n) > 0
            self.collision_success = np.where(possible >= MIN_LINK_RATE_BPS, kept / np.maximum(possible, 1e-300),
                                              np.where(sends, 0.0, 1.0))
        return goodput

    def _served_links(self) -> np.ndarray:
        """(L, 2) sorted: the routes' links and, under random access, the links of queues held off the
        working paths by a route change (a radio attempts every queue it can forward)."""
        n = self.n
        codes = [np.asarray(path[:-1], dtype=np.int64) * n + np.asarray(path[1:], dtype=np.int64)
                 for path in self.paths() if path]
        if not self.fdm:
            held = routable_mask(self.next_hop, self.destinations) & (self.queues_bits > 0) & (self.next_hop >= 0)
            sessions, nodes = np.nonzero(held)
            codes.append(nodes * n + self.next_hop[sessions, nodes])
        unique = np.unique(np.concatenate(codes)) if codes else np.zeros(0, dtype=np.int64)  # sorted (tx, rx)
        return np.stack([unique // n, unique % n], axis=1).astype(np.int64)

    def _goodput_plan(self) -> _GoodputPlan:
        rs = self.radio_state
        plan = self._plan
        # the served links follow from the routing table and (random access) the queues, which the
        # world replaces rather than edits: within one period's airtime passes the plan stands
        if (plan is not None and plan.radio_state is rs and plan.routes is self.next_hop
                and plan.queues is self.queues_bits and np.array_equal(plan.failed, self.failed)):
            return plan
        links = self._served_links()
        goodput = np.array(rs.goodput_bps, dtype=float)
        goodput[self.failed, :] = 0.0
        goodput[:, self.failed] = 0.0
        tx, rx = links[:, 0], links[:, 1]
        power = np.asarray(self.tx_power_w, dtype=np.float64)
        terms = link_interference_terms_w(rs.gain, power, np.asarray(self.channel, dtype=np.int64), links,
                                          self.scenario.channel)
        alone = gmsk_goodput_bps(np.asarray(rs.gain)[tx, rx].astype(float) * self.tx_power_w[tx] / rs.noise_w,
                                 self.scenario.channel)
        self._plan = _GoodputPlan(
            radio_state=rs, routes=self.next_hop, queues=self.queues_bits, failed=self.failed.copy(),
            goodput=goodput, links=links,
            terms=terms, signal_w=link_signal_w(rs.gain, power, links), dead=self.failed[tx] | self.failed[rx],
            possible=np.bincount(tx, weights=alone, minlength=self.n),
        )
        return self._plan

    def _setpoints(self, commands: Commands) -> FlightSetpoints:
        self.motion_mode, flight_mode, value = motion_setpoints(
            commands.motion_mode, commands.position_m, commands.velocity_mps, self.fixed | self.failed,
            self.motion_mode, self.hover_target_m, self.positions_m)
        return FlightSetpoints(mode=flight_mode, value=value)

    # --- read-outs ------------------------------------------------------------------------
    def paths(self) -> tuple[tuple[int, ...] | None, ...]:
        """Each session's route (source..destination), None when broken; traced once per routing table."""
        if self._paths_of is not self.next_hop:
            out = []
            for s in range(self.num_sessions):
                path = trace_path(self.next_hop[s], self.sources[s], self.destinations[s])
                out.append(tuple(int(i) for i in path) if path else None)
            self._paths, self._paths_of = tuple(out), self.next_hop
        return self._paths

    def battery_fraction(self) -> np.ndarray:
        drained = self.time_s / self.config.battery_autonomy_s
        return np.where(self.static, 1.0, np.clip(1.0 - drained, 0.0, 1.0))

    def objective_value(self) -> float:
        return objective_value(self.config.objective, self.throughput_bps, self.session_active,
                               self.min_rate_bps, self.tx_power_w, self.on_air > 0, self.p_max_w)

    def view_inputs(self) -> ViewInputs:
        rs = self.radio_state
        return ViewInputs(
            positions_m=self.positions_m, velocities_mps=self.velocities_mps,
            battery_fraction=self.battery_fraction(), fixed=self.fixed, tx_power_dbm=self.tx_power_dbm,
            noise_w=rs.noise_w, received_interference_w=self.measured_interference_w,
            gain=self.measured_gain,
            sinr=self.measured_sinr, sub_band=self.channel, in_range=self.in_range, next_hop=self.next_hop,
            hop_index=self.hop_index,
            roles=self.roles, sources=self.sources, destinations=self.destinations,
            session_active=self.session_active, source_rate_bps=self.source_rate_bps,
            queues_bits=self.queues_bits, throughput_bps=self.throughput_bps,
            forwarded_bps=self.forwarded_bps, dropped_bps=self.dropped_bps, inbox=self.inbox,
        )

    def snapshot(self) -> Snapshot:
        rs = self.radio_state
        return Snapshot(
            time_s=self.time_s, step=self.step_count, node_ids=self.scenario.node_ids,
            session_ids=tuple(s.id for s in self.scenario.sessions),
            positions_m=self.positions_m.copy(), velocities_mps=self.velocities_mps.copy(),
            tx_power_w=self.tx_power_w.copy(), airtime=self.airtime.copy(), on_air=self.on_air.copy(),
            channel=self.channel.copy(),
            gain=rs.gain.copy(), noise_w=rs.noise_w, interference_w=rs.interference_w.copy(),
            sinr=rs.sinr.copy(), goodput_bps=self.link_goodput_bps.copy(), capacity_bps=rs.capacity_bps.copy(),
            routes=self.next_hop.copy(), paths=self.paths(), queues_bits=self.queues_bits.copy(),
            source_rate_bps=self.source_rate_bps.copy(), session_active=self.session_active.copy(),
            session_throughput_bps=self.throughput_bps.copy(), forwarded_bps=self.forwarded_bps.copy(),
            dropped_bps=self.dropped_bps.copy(), objective=self.config.objective,
            objective_value=self.objective_value(),
        ).freeze()
