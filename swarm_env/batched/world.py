"""B independent worlds of one scenario, one control period per `step`, as array operations.

`BatchedWorld` is `swarm_env.environment.world.SwarmWorld` with a leading world axis. It runs the
single world's step in the single world's order (setpoints, flight, on-air set, sub-bands, radio,
link goodput, data plane, AIMD, radio range, messages) on the batched layers of this package, each of
which equals the single layer world by world. World k reset with seed s draws exactly what a
`SwarmWorld` reset with s draws: one `SeedSequence(s)` spawned into the same six streams (flight,
radio, fading, messages, placement, measurements). So world k's `snapshot(k)` equals that world's
`Snapshot` (tests/env/test_batched_world.py).

Under random access each world makes its own airtime fixed-point passes and stops when its own
airtimes settle, as the single world does; worlds still iterating are the only ones stepped again.
The data plane's sub-step count follows each world's longest route, so worlds are grouped by it.

What is not batched: the PyBullet backend (kinematic flight only), and physics steps per period
must be a whole number, because the worlds share one physics clock while they reset at different
times.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from swarm_env.batched.channels import BatchedSubBands
from swarm_env.batched.commands import KEEP_SUB_BAND_REQUEST, BatchedCommands
from swarm_env.batched.flight import BatchedKinematicFlight
from swarm_env.batched.flow import BatchedFlowResult, advance_flow_batched
from swarm_env.batched.goodput import (
    RandomAccessGoodput,
    fdm_link_goodput_batched,
    route_links_batched,
    served_links_batched,
)
from swarm_env.batched.messages import BatchedMessageChannel
from swarm_env.batched.on_air import fdm_on_air_batched
from swarm_env.batched.radio import BatchedRadioModel, BatchedRadioState
from swarm_env.batched.routing import hop_indices_batched
from swarm_env.batched.transport import next_source_rates_batched
from swarm_env.batched.worlds import check_num_worlds
from swarm_env.environment.actions import MOTION_HOVER
from swarm_env.environment.config import FDM_CONTROL_RANGE_SNR_DB, EnvConfig
from swarm_env.environment.observations import ViewInputs
from swarm_env.environment.rewards import objective_value
from swarm_env.environment.snapshot import Snapshot
from swarm_env.environment.world import (
    AIRTIME_FIXED_POINT_PASSES,
    AIRTIME_TOLERANCE,
    FLOW_SUBSTEPS,
    ScenarioFacts,
    jittered_start_positions,
    measured_reading,
    motion_setpoints,
    world_flight_config,
)
from swarm_env.errors import ScenarioError, SwarmEnvError, field_error
from swarm_env.messages import Inbox
from swarm_env.network import AimdParams, min_hop_routes, trace_path
from swarm_env.network.mac import backoff_cap
from swarm_env.radio.range import in_radio_range
from swarm_env.scenario import Scenario
from swarm_env.units import dbm_to_w

_FLOW_FIELDS = ("queues_bits", "offered_bits", "delivered_bits", "transmitted_bits", "dropped_bits",
                "airtime_by_session", "airtime", "link_carried_bits")
_RADIO_FIELDS = ("gain", "interference_w", "sinr", "goodput_bps", "capacity_bps")


def seeds_for_worlds(seed: int | Sequence[int | None] | None, num_worlds: int) -> list[int | None]:
    """One seed per world: ``seed + k`` for an int, the sequence itself (one per world), or None for
    fresh entropy in every world."""
    if seed is None:
        return [None] * num_worlds
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        if seed < 0:
            raise field_error("seed", seed, "an integer >= 0, a sequence of one per world, or None", SwarmEnvError)
        return [int(seed) + k for k in range(num_worlds)]
    seeds = list(seed)
    if len(seeds) != num_worlds:
        raise field_error("seed", f"{len(seeds)} seeds", f"one per world ({num_worlds}), an integer or None",
                          SwarmEnvError)
    for k, s in enumerate(seeds):
        if s is not None and (isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0):
            raise field_error(f"seed[{k}]", s, "an integer >= 0 or None", SwarmEnvError)
    return [None if s is None else int(s) for s in seeds]


class BatchedWorld(ScenarioFacts):
    """B `SwarmWorld`s of one scenario stepped together (see the module docstring)."""

    def __init__(self, scenario: Scenario, config: EnvConfig, num_worlds: int) -> None:
        self.num_worlds = b = check_num_worlds(num_worlds)
        if config.physics != "kinematic":
            raise field_error("physics", config.physics, "'kinematic' (the batched world has no PyBullet backend)",
                              ScenarioError)
        hz = config.resolved_physics_hz
        steps = scenario.control_period_s * hz
        if abs(steps - round(steps)) > 1e-9:
            raise field_error("physics_hz", hz, f"a rate giving a whole number of physics steps per control period "
                              f"({scenario.control_period_s} s) in the batched world", ScenarioError)
        super().__init__(scenario, config)
        sc, n = scenario, scenario.num_nodes
        self.session_start_s = np.array([s.start_s for s in sc.sessions], dtype=float)
        self.session_stop_s = np.array([math.inf if s.stop_s is None else s.stop_s for s in sc.sessions], dtype=float)
        self.flight = BatchedKinematicFlight(world_flight_config(sc, hz), b)
        self.radio = BatchedRadioModel(sc.channel, *sc.obstacle_arrays(), num_worlds=b)
        self.messages = BatchedMessageChannel(b, n, config.message_size, config.message_loss,
                                              config.message_delay_steps)
        self.sub_bands = BatchedSubBands(sc, b)
        self.aimd = AimdParams(
            increase_bps=sc.network.aimd_increase_bps, decrease_factor=sc.network.aimd_decrease_factor,
            min_rate_bps=tuple(self.min_rate_bps), max_rate_bps=tuple(self.max_rate_bps),
        )
        self._fading_rngs: list[np.random.Generator] = []
        self._measure_rngs: list[np.random.Generator] = []
        self._has_reset = False

    # --- episode control ------------------------------------------------------------------
    def reset(self, seed: int | Sequence[int | None] | None = None) -> None:
        """Start every world: world k with ``seed + k`` (an int), ``seed[k]`` (a sequence) or fresh entropy."""
        b, n, s = self.num_worlds, self.n, self.num_sessions
        seeds = seeds_for_worlds(seed, b)
        self.step_count = np.zeros(b, dtype=np.int64)
        self.failed = np.zeros((b, n), dtype=bool)
        self.mac_cap = np.ones((b, n))
        self.collision_success = np.ones((b, n))
        self.positions_m = np.zeros((b, n, 3))
        self.velocities_mps = np.zeros((b, n, 3))
        self.hover_target_m = np.zeros((b, n, 3))
        self.motion_mode = np.full((b, n), MOTION_HOVER)
        self.tx_power_dbm = np.tile(self.p_max_dbm, (b, 1))
        self.next_hop = np.full((b, s, n), -1, dtype=np.int64)
        self.aimd_rate_bps = np.zeros((b, s))
        self.source_rate_bps = np.zeros((b, s))
        self.queues_bits = np.zeros((b, s, n))
        self.throughput_bps = np.zeros((b, s))
        self.forwarded_bps = np.zeros((b, s, n))
        self.dropped_bps = np.zeros((b, s, n))
        self.airtime = np.zeros((b, n))
        self.on_air = np.zeros((b, n))
        self.requested_sub_band = np.full((b, n), -1, dtype=np.int64)
        self.in_range = np.zeros((b, n, n), dtype=bool)
        self._fading_rngs = [np.random.default_rng(0)] * b
        self._measure_rngs = [np.random.default_rng(0)] * b
        self._has_reset = True
        self._start(np.arange(b), seeds, everything=True)

    def reset_worlds(self, worlds: Sequence[int] | np.ndarray, seeds: Sequence[int | None]) -> None:
        """Start only the listed worlds again (the auto-reset of finished episodes), world ``worlds[i]``
        with ``seeds[i]``; the other worlds are left exactly as they were."""
        self._require_reset()
        index = np.asarray(worlds, dtype=np.int64).reshape(-1)
        if index.size and (index.min() < 0 or index.max() >= self.num_worlds or np.unique(index).size != index.size):
            raise field_error("worlds", index.tolist(), f"distinct world indices 0..{self.num_worlds - 1}",
                              SwarmEnvError)
        if len(seeds) != index.size:
            raise field_error("seeds", f"{len(seeds)} seeds", f"one per world reset ({index.size})", SwarmEnvError)
        if index.size:
            self._start(index, seeds_for_worlds(list(seeds), index.size), everything=False)

    def _start(self, index: np.ndarray, seeds: list[int | None], everything: bool) -> None:
        """The single world's `reset` for the worlds ``index``."""
        n = self.n
        streams = [np.random.SeedSequence(s).spawn(6) for s in seeds]
        # flight_seq is unused by the kinematic backend, as in the single world
        radio_rngs = [np.random.default_rng(st[1]) for st in streams]
        for k, st in zip(index, streams, strict=True):
            self._fading_rngs[k] = np.random.default_rng(st[2])
            self._measure_rngs[k] = np.random.default_rng(st[5])
        start = np.stack([jittered_start_positions(self.scenario, np.random.default_rng(st[4])) for st in streams])
        if everything:
            self.flight.reset(start)
            self.radio.reset(n, radio_rngs)
            self.messages.reset([np.random.default_rng(st[3]) for st in streams])
        else:
            self.flight.reset_worlds(index, start)
            self.radio.reset_worlds(index, radio_rngs)
            self.messages.reset([np.random.default_rng(st[3]) for st in streams], worlds=index)
        self.step_count[index] = 0
        self.failed[index] = False
        self.mac_cap[index] = 1.0
        self.collision_success[index] = 1.0
        self.positions_m[index] = self.flight.positions_m[index]
        self.velocities_mps[index] = self.flight.velocities_mps[index]
        self.hover_target_m[index] = self.positions_m[index]
        self.motion_mode[index] = MOTION_HOVER
        self.tx_power_dbm[index] = self.p_max_dbm
        active = self._active_sessions()
        if everything:
            self.session_active = active
        else:
            self.session_active[index] = active[index]
        gain = self.radio.gain(self.positions_m)[index]  # the reset-time gain, drawn from the radio's own generators
        in_range = self._reachable(gain, self.failed[index])
        self.in_range[index] = in_range
        for row, k in enumerate(index):
            self.next_hop[k] = min_hop_routes(in_range[row], self.destinations)
        initial = np.clip(np.full(self.num_sessions, self.scenario.network.initial_rate_bps),
                          self.min_rate_bps, self.max_rate_bps)
        self.aimd_rate_bps[index] = initial
        self.source_rate_bps[index] = initial
        for name in ("queues_bits", "throughput_bps", "forwarded_bps", "dropped_bps"):
            getattr(self, name)[index] = 0.0
        self.hop_index = hop_indices_batched(self.next_hop, self.sources, self.destinations)
        # before any traffic has flowed, count every node on an active route as transmitting
        members = self._route_members_transmitting()
        self.airtime[index] = members[index]
        self.on_air[index] = members[index]
        self.requested_sub_band[index] = -1
        self.inbox = self.messages.inbox()
        self._evaluate_radio(None if everything else index)

    def step(self, commands: BatchedCommands) -> None:
        """One control period in every world."""
        self._require_reset()
        commands.check(self.num_worlds, self.n, self.num_sessions, self.config.message_size)
        sc = self.scenario
        dt = sc.control_period_s
        s_idx = np.arange(self.num_sessions)
        self.session_active = self._active_sessions()
        self.tx_power_dbm = np.clip(np.asarray(commands.tx_power_dbm, dtype=float), self.p_min_dbm, self.p_max_dbm)
        next_hop = np.array(commands.next_hop, dtype=np.int64)
        next_hop[:, s_idx, self.destinations] = -1
        next_hop = np.where(self.failed[:, None, :], -1, next_hop)
        self.next_hop = next_hop
        self.hop_index = hop_indices_batched(next_hop, self.sources, self.destinations)
        controller_rates = np.clip(commands.source_rate_bps, self.min_rate_bps, self.max_rate_bps)
        self.source_rate_bps = np.where(commands.set_rate, controller_rates, self.aimd_rate_bps)
        if commands.sub_band is not None:
            wish = np.asarray(commands.sub_band, dtype=np.int64)
            self.requested_sub_band = np.where(wish == KEEP_SUB_BAND_REQUEST, self.requested_sub_band, wish)
        self.motion_mode, flight_mode, value = motion_setpoints(
            commands.motion_mode, commands.position_m, commands.velocity_mps, self.fixed[None, :] | self.failed,
            self.motion_mode, self.hover_target_m, self.positions_m)
        self.flight.apply(flight_mode, value)
        self.flight.advance(dt)
        self.positions_m = self.flight.positions_m.copy()
        self.velocities_mps = self.flight.velocities_mps.copy()
        if self.fdm:
            self.on_air = fdm_on_air_batched(self.hop_index, self.destinations, self.session_active,
                                             self.queues_bits, self.failed)
        self._evaluate_radio(None)
        offered = np.where(self.session_active, self.source_rate_bps, 0.0)
        flow = self._advance_fdm(offered) if self.fdm else self._advance_random_access(offered)
        self.queues_bits = flow.queues_bits
        self.throughput_bps = flow.throughput_bps
        self.forwarded_bps = flow.transmitted_bits / dt
        self.dropped_bps = flow.dropped_bits / dt
        self.airtime = flow.airtime
        if not self.fdm:
            self.on_air = self.airtime.copy()
            self.mac_cap = backoff_cap(self.mac_cap, self.collision_success, self.on_air > 0)
        self.aimd_rate_bps = next_source_rates_batched(self.source_rate_bps, flow, self.sources, self.aimd)
        self.in_range = self._reachable(self.radio_state.gain, self.failed)
        self.messages.send(commands.messages, self._control_reach(self.radio_state.gain))
        self.inbox = self.messages.advance()
        self.step_count += 1

    def fail(self, world: int, index: int) -> None:
        """Node ``index`` of world ``world`` is out from now on (`SwarmWorld.fail`)."""
        self._require_reset()
        self.failed[world, index] = True
        self.queues_bits[world, :, index] = 0.0
        self.airtime[world, index] = 0.0
        self.on_air[world, index] = 0.0
        self.hover_target_m[world, index] = self.positions_m[world, index]

    def close(self) -> None:
        """Nothing to release: the batched layers hold no engine."""

    # --- pieces ---------------------------------------------------------------------------
    @property
    def time_s(self) -> np.ndarray:
        """(B,) each world's simulated time."""
        return self.step_count * self.scenario.control_period_s

    def _require_reset(self) -> None:
        if not self._has_reset:
            raise RuntimeError("BatchedWorld.reset(seed) must be called before use")

    def _active_sessions(self) -> np.ndarray:
        t = self.time_s[:, None]
        scheduled = (t >= self.session_start_s) & (t < self.session_stop_s)
        return scheduled & ~self.failed[:, self.sources] & ~self.failed[:, self.destinations]

    def _reachable(self, gain: np.ndarray, failed: np.ndarray, level_db: float | None = None) -> np.ndarray:
        """Radio range (or the given level) per world, failed nodes out of it."""
        level = self.config.neighbor_snr_db if level_db is None else level_db
        reach = in_radio_range(gain, self.p_max_w, self.noise_w, level)
        reach &= ~failed[:, :, None]
        reach &= ~failed[:, None, :]
        return reach

    def _control_reach(self, gain: np.ndarray) -> np.ndarray:
        level = self.config.control_range_snr_db
        if level is None and self.fdm:
            level = FDM_CONTROL_RANGE_SNR_DB
        if level is None:
            return self.in_range
        return self._reachable(gain, self.failed, level)

    def _route_members_transmitting(self) -> np.ndarray:
        transmits = (self.hop_index >= 0) & (np.arange(self.n) != self.destinations[:, None])
        return (transmits & self.session_active[..., None]).any(axis=1).astype(float)

    def _evaluate_radio(self, worlds: np.ndarray | None) -> None:
        """The single world's `_evaluate_radio` for every world (``worlds`` None) or only the listed
        ones: the others' radio state, goodputs and readings are kept, and their generators untouched."""
        b = self.num_worlds
        chosen = np.arange(b) if worlds is None else worlds
        rngs = list(self._fading_rngs)
        if worlds is not None:  # the other worlds' fading draws are thrown away: give them a spare generator
            keep = np.setdiff1d(np.arange(b), worlds)
            for k in keep:
                rngs[k] = np.random.default_rng(0)
        channel = self.sub_bands(self.next_hop, self.requested_sub_band, self.hop_index)
        tx_power_w = np.where(self.failed, 0.0, dbm_to_w(self.tx_power_dbm))
        state = self.radio.evaluate(self.positions_m, tx_power_w, self.on_air, channel, rngs=rngs)
        active_power = tx_power_w * self.on_air
        received = np.matmul(active_power[:, None, :], state.gain)[:, 0, :]
        goodput, success = self._link_goodput(state, tx_power_w, channel, self.on_air)
        sigma = self.scenario.channel.measurement_noise_db
        if sigma > 0:  # each world draws its reading errors from its own generator, in the single order
            readings = [tuple(measured_reading(v, sigma, self._measure_rngs[k])
                              for v in (state.gain[k], state.sinr[k], received[k])) for k in chosen]
            measured = tuple(np.stack([r[j] for r in readings]) for j in range(3))
        elif worlds is None:  # exact readings
            measured = (state.gain, state.sinr, received)
        else:
            measured = tuple(np.asarray(v)[worlds] for v in (state.gain, state.sinr, received))
        if worlds is None:
            self.channel, self.tx_power_w, self.radio_state = channel, tx_power_w, state
            self.received_interference_w, self.link_goodput_bps = received, goodput
            self.collision_success = success
            self.measured_gain, self.measured_sinr, self.measured_interference_w = measured
            return
        self.channel[worlds], self.tx_power_w[worlds] = channel[worlds], tx_power_w[worlds]
        rs = self.radio_state
        self.radio_state = BatchedRadioState(noise_w=state.noise_w, **{
            name: _with_rows(getattr(rs, name), getattr(state, name), worlds) for name in _RADIO_FIELDS})
        self.received_interference_w[worlds] = received[worlds]
        self.link_goodput_bps[worlds] = goodput[worlds]
        self.collision_success[worlds] = success[worlds]
        self.measured_gain[worlds], self.measured_sinr[worlds], self.measured_interference_w[worlds] = measured
        if not self.fdm:
            self._plan = None  # rebuilt at the next step's radio evaluation

    def _link_goodput(self, state: BatchedRadioState, tx_power_w: np.ndarray, channel: np.ndarray,
                      activity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(the data plane's (B, N, N) goodput matrix, each radio's collision measure)."""
        if self.fdm:
            links = route_links_batched(self.next_hop, self.hop_index, self.destinations)
            goodput = fdm_link_goodput_batched(state.goodput_bps, state.gain, tx_power_w, activity, channel, links,
                                               self.failed, state.noise_w, self.scenario.channel)
            return goodput, np.ones_like(activity)
        links = served_links_batched(self.next_hop, self.hop_index, self.destinations, self.queues_bits)
        self._plan = RandomAccessGoodput(state.goodput_bps, state.gain, tx_power_w, channel, links, self.failed,
                                         state.noise_w, self.scenario.channel)
        goodput = self._plan.evaluate(activity)
        return goodput, self._plan.collision_success

    def _substeps(self) -> np.ndarray:
        """(B,) the data plane's sub-steps per world: at least one per hop of its longest route."""
        reached = self.hop_index[:, np.arange(self.num_sessions), self.destinations]  # hop count, -1 broken
        longest = np.where(reached.max(axis=1, initial=-1) >= 0, reached.max(axis=1, initial=-1), 1)
        return np.maximum(FLOW_SUBSTEPS, longest + 1)

    def _flow(self, worlds: np.ndarray, offered: np.ndarray, goodput: np.ndarray,
              airtime_cap: np.ndarray | None) -> dict[str, np.ndarray]:
        """The data plane of the listed worlds (each with its own sub-step count); rows in ``worlds`` order."""
        part = advance_flow_batched(
            self.queues_bits[worlds], self.next_hop[worlds], goodput[worlds], offered[worlds], self.sources,
            self.destinations, self.session_active[worlds], self.scenario.network.buffer_bits,
            self.scenario.control_period_s, n_substeps=self._substeps()[worlds],
            airtime_cap=None if airtime_cap is None else airtime_cap[worlds], attempt_dead_links=not self.fdm)
        return {name: getattr(part, name) for name in _FLOW_FIELDS}

    def _result(self, fields: dict[str, np.ndarray]) -> BatchedFlowResult:
        return BatchedFlowResult(dt_s=float(self.scenario.control_period_s), **fields)

    def _advance_fdm(self, offered: np.ndarray) -> BatchedFlowResult:
        return self._result(self._flow(np.arange(self.num_worlds), offered, self.link_goodput_bps, None))

    def _advance_random_access(self, offered: np.ndarray) -> BatchedFlowResult:
        """The single world's damped airtime passes, each world stopping when its own airtimes settle."""
        b = self.num_worlds
        activity = self.on_air.copy()
        final: dict[str, np.ndarray] = {}
        pending = np.arange(b)
        for fixed_point_pass in range(AIRTIME_FIXED_POINT_PASSES):
            part = self._flow(pending, offered, self.link_goodput_bps, self.mac_cap)
            airtime = part["airtime"]
            settled = np.max(np.abs(airtime - activity[pending]), axis=1, initial=0.0) <= AIRTIME_TOLERANCE
            done = settled | (fixed_point_pass + 1 == AIRTIME_FIXED_POINT_PASSES)
            for name, value in part.items():
                if name not in final:
                    final[name] = np.empty((b, *value.shape[1:]))
                final[name][pending[done]] = value[done]
            still = pending[~done]
            if not still.size:
                break
            activity[still] = 0.5 * (activity[still] + airtime[~done])
            self.link_goodput_bps = self._plan.evaluate(activity, worlds=still)
            self.collision_success = self._plan.collision_success
            pending = still
        return self._result(final)

    # --- read-outs ------------------------------------------------------------------------
    def paths(self, world: int) -> tuple[tuple[int, ...] | None, ...]:
        """World ``world``'s session routes (source..destination), None when broken."""
        out = []
        for s in range(self.num_sessions):
            path = trace_path(self.next_hop[world, s], self.sources[s], self.destinations[s])
            out.append(tuple(int(i) for i in path) if path else None)
        return tuple(out)

    def battery_fraction(self) -> np.ndarray:
        """(B, N) each aircraft's battery left; ground nodes 1."""
        drained = self.time_s[:, None] / self.config.battery_autonomy_s
        return np.where(self.static, 1.0, np.clip(1.0 - drained, 0.0, 1.0))

    def objective_value(self, world: int) -> float:
        return objective_value(self.config.objective, self.throughput_bps[world], self.session_active[world],
                               self.min_rate_bps, self.tx_power_w[world], self.on_air[world] > 0, self.p_max_w)

    def view_inputs(self, world: int) -> ViewInputs:
        """World ``world``'s truth the agents' views are cut from (`SwarmWorld.view_inputs`)."""
        k = world
        return ViewInputs(
            positions_m=self.positions_m[k], velocities_mps=self.velocities_mps[k],
            battery_fraction=self.battery_fraction()[k], fixed=self.fixed, tx_power_dbm=self.tx_power_dbm[k],
            noise_w=self.radio_state.noise_w, received_interference_w=self.measured_interference_w[k],
            gain=self.measured_gain[k], sinr=self.measured_sinr[k], sub_band=self.channel[k],
            in_range=self.in_range[k], next_hop=self.next_hop[k], hop_index=self.hop_index[k], roles=self.roles,
            sources=self.sources, destinations=self.destinations, session_active=self.session_active[k],
            source_rate_bps=self.source_rate_bps[k], queues_bits=self.queues_bits[k],
            throughput_bps=self.throughput_bps[k], forwarded_bps=self.forwarded_bps[k],
            dropped_bps=self.dropped_bps[k], inbox=self.world_inbox(k),
        )

    def batched_view_inputs(self) -> ViewInputs:
        """Every world's view truth at once: `ViewInputs` whose arrays carry the leading world axis
        (the inbox a `BatchedInbox`); the static facts (roles, sessions, ``fixed``) are shared."""
        return ViewInputs(
            positions_m=self.positions_m, velocities_mps=self.velocities_mps,
            battery_fraction=self.battery_fraction(), fixed=self.fixed, tx_power_dbm=self.tx_power_dbm,
            noise_w=self.radio_state.noise_w, received_interference_w=self.measured_interference_w,
            gain=self.measured_gain, sinr=self.measured_sinr, sub_band=self.channel, in_range=self.in_range,
            next_hop=self.next_hop, hop_index=self.hop_index, roles=self.roles, sources=self.sources,
            destinations=self.destinations, session_active=self.session_active, source_rate_bps=self.source_rate_bps,
            queues_bits=self.queues_bits, throughput_bps=self.throughput_bps, forwarded_bps=self.forwarded_bps,
            dropped_bps=self.dropped_bps, inbox=self.inbox,
        )

    def world_inbox(self, world: int) -> Inbox:
        return self.inbox.world(world)

    def snapshot(self, world: int) -> Snapshot:
        """World ``world``'s ground truth, as `SwarmWorld.snapshot` gives it."""
        self._require_reset()
        if isinstance(world, bool) or not isinstance(world, (int, np.integer)) or not 0 <= world < self.num_worlds:
            raise field_error("world", world, f"an integer in 0..{self.num_worlds - 1}", SwarmEnvError)
        k = int(world)
        rs = self.radio_state.world(k)
        sc = self.scenario
        return Snapshot(
            time_s=float(self.time_s[k]), step=int(self.step_count[k]), node_ids=sc.node_ids,
            session_ids=tuple(s.id for s in sc.sessions),
            positions_m=self.positions_m[k].copy(), velocities_mps=self.velocities_mps[k].copy(),
            tx_power_w=self.tx_power_w[k].copy(), airtime=self.airtime[k].copy(), on_air=self.on_air[k].copy(),
            channel=self.channel[k].copy(), gain=rs.gain.copy(), noise_w=rs.noise_w,
            interference_w=rs.interference_w.copy(), sinr=rs.sinr.copy(),
            goodput_bps=self.link_goodput_bps[k].copy(), capacity_bps=rs.capacity_bps.copy(),
            routes=self.next_hop[k].copy(), paths=self.paths(k), queues_bits=self.queues_bits[k].copy(),
            source_rate_bps=self.source_rate_bps[k].copy(), session_active=self.session_active[k].copy(),
            session_throughput_bps=self.throughput_bps[k].copy(), forwarded_bps=self.forwarded_bps[k].copy(),
            dropped_bps=self.dropped_bps[k].copy(), objective=self.config.objective,
            objective_value=self.objective_value(k),
        ).freeze()


def _with_rows(old: np.ndarray, new: np.ndarray, rows: np.ndarray) -> np.ndarray:
    out = np.array(old, copy=True)
    out[rows] = new[rows]
    return out
