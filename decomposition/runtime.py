"""A synchronous harness for the distributed node programs: every node measures, solves, broadcasts.

``run_distributed`` plays the network for a number of control iterations. Per iteration it builds
each node's :class:`~decomposition.solvers.base.NodeInputs` from the true :class:`LinkSet` as that
node's radio would measure it (its incoming links' SINR, gain, interference and traffic, the
feedback of its outgoing links, the total power on each sub-channel at its antenna, its gains to
the neighbors it hears), hands it the newest messages of its neighbors, applies the decisions
(power, source rates, next hops, motion setpoints) and moves the broadcasts through
:class:`~decomposition.broadcasts.Broadcasts` (`swarm_env.messages.MessageChannel`'s delivery: delay
1 step, seeded loss, only between neighbors in range). It records what an evaluator needs: powers,
rates, the objective on the exact capacity model (``shannon_capacity_bps`` with the fitted gap), the
largest constraint violation and the wall time of every iteration.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from decomposition.broadcasts import Broadcasts
from decomposition.directive import Directive
from decomposition.roles import NodeRole
from decomposition.solvers import make_node_solver
from decomposition.solvers.base import InLink, MessageLayout, NodeInputs, NodeSolution, NodeSolver, OutLink
from decomposition.state import LinkSet, NetworkState
from swarm_env.network import trace_path
from swarm_env.radio.capacity import fit_gap, shannon_capacity_bps
from swarm_env.radio.range import in_radio_range
from swarm_env.radio.sinr import channel_leakage_matrix
from swarm_env.scenario import Scenario
from swarm_env.units import dbm_to_w

# control messages reach a neighbor whose SNR at full power is at least this (a robust control channel);
# harnesses take ``control_range_db`` to model a more sensitive one (e.g. spread-spectrum control at -10 dB)
MESSAGE_RANGE_SNR_DB = 0.0


@dataclass
class DistributedTrace:
    """Per-iteration record of a distributed run (T iterations, N nodes, S sessions)."""

    objective_name: str
    power_w: np.ndarray  # (T, N) powers decided at each iteration
    rates_bps: np.ndarray  # (T, S)
    objective: np.ndarray  # (T,) Σ log r_s (rate problems, nominal rates) or Σ_transmitters p (min_power)
    # (T,) Σ log r̂_s with r̂_s = r_s·min_{l∈s} min(1, c_l/load_l); the objective itself for min_power
    delivered_objective: np.ndarray
    violation: np.ndarray  # (T,) max load/c − 1 (rate problems) or max relative SINR shortfall (min_power), ≥ 0
    iteration_time_s: np.ndarray  # (T,) wall time of all node solves plus the harness of one iteration
    solver_time_s: np.ndarray  # (T,) wall time of the node solves alone
    next_hop: np.ndarray  # (T, S, N)
    positions_m: np.ndarray  # (T, N, 3)
    failures: list[tuple[int, int, str]] = field(default_factory=list)  # (iteration, node, status)

    @property
    def iterations(self) -> int:
        return len(self.objective)


def power_limits_w(directive: Directive, scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    lo_dbm, hi_dbm = scenario.power_limits_dbm()
    ids = scenario.node_ids
    lo = np.array([directive.constraint("p_min_dbm", nid, lo_dbm[i]) for i, nid in enumerate(ids)], dtype=float)
    hi = np.array([directive.constraint("p_max_dbm", nid, hi_dbm[i]) for i, nid in enumerate(ids)], dtype=float)
    return dbm_to_w(lo), dbm_to_w(hi)


def message_neighbors(state: NetworkState, p_max_w: np.ndarray, snr_db: float = MESSAGE_RANGE_SNR_DB) -> np.ndarray:
    """(N, N) bool: receiver k hears sender i's control broadcast (SNR at full power ≥ ``snr_db``)."""
    return in_radio_range(state.gain, p_max_w, state.noise_w, snr_db)


@dataclass(frozen=True)
class Measurements:
    """What every radio measures at one moment, computed once per iteration for all nodes."""

    sinr: np.ndarray  # (L,)
    interference_w: np.ndarray  # (L,) N + Σ_j F_lj·p_j
    load_bps: np.ndarray  # (L,)
    received_w: np.ndarray  # (N, K) N + Σ_{j transmitting} ζ(c_j, c)·G[j, k]·p_j
    link_sessions: tuple[tuple[int, ...], ...]
    paths: tuple[tuple[int, ...] | None, ...]  # per session: the current path (None if inactive/broken)
    endpoints: tuple[np.ndarray, np.ndarray]  # (sources, destinations) of the sessions

    @classmethod
    def take(cls, state: NetworkState, links: LinkSet, scenario: Scenario, power_w: np.ndarray,
             rates_bps: np.ndarray) -> Measurements:
        n = scenario.num_nodes
        src, dst = scenario.session_endpoints()
        zeta = channel_leakage_matrix(scenario.channel.num_channels, scenario.channel.adjacent_channel_leakage)
        transmitting = np.zeros(n, dtype=bool)
        transmitting[links.transmitters] = True
        arriving = np.where(transmitting[:, None], state.gain * power_w[:, None], 0.0)  # [j, k]
        received = links.noise_w + arriving.T @ zeta[links.channel, :]  # (N, K)
        paths = []
        for s in range(len(src)):
            path = trace_path(state.next_hop[s], int(src[s]), int(dst[s])) if state.session_active[s] else None
            paths.append(None if path is None else tuple(path))
        return cls(links.sinr(power_w), links.noise_w + links.cross_gain @ power_w, links.routing @ rates_bps,
                   received, tuple(tuple(int(s) for s in np.flatnonzero(row)) for row in links.routing),
                   tuple(paths), (src, dst))


def ack_feedback(measured: Measurements, layout: MessageLayout,
                 last_messages: np.ndarray | None) -> dict[int, tuple[float, int]]:
    """session -> (Σ λ_l over its path, hops): what its ACKs carry back to the source.

    Every receiver stamps the price it computed for the in-link a packet arrived on (the λ_l of its last
    broadcast) into the packet; the destination echoes the sum, so the source learns its path price
    within one period (REM/ECN-style in-band marking, MATH.md §4 "from ACK piggyback") instead of one
    hop per iteration through the control messages. Sessions with a link whose receiver has not yet
    published a price get none.
    """
    if last_messages is None:
        return {}
    out = {}
    for s, path in enumerate(measured.paths):
        if path is None or len(path) < 2:
            continue
        total = 0.0
        for a, b in itertools.pairwise(path):
            slots = layout.slots(last_messages[b])
            hit = np.flatnonzero(slots[:, 0] == a)
            if hit.size == 0:
                break
            total += float(slots[hit[0], 2])
        else:
            out[s] = (total, len(path) - 1)
    return out


def build_inputs(index: int, state: NetworkState, links: LinkSet, scenario: Scenario, power_w: np.ndarray,
                 rates_bps: np.ndarray, p_limits_w: tuple[np.ndarray, np.ndarray], hears: np.ndarray,
                 inbox: dict[int, np.ndarray], step: int, measured: Measurements | None = None,
                 ack: dict[int, tuple[float, int]] | None = None) -> NodeInputs:
    """Node ``index``'s measurements of the true network, plus its inbox (see the module docstring)."""
    m = Measurements.take(state, links, scenario, power_w, rates_bps) if measured is None else measured
    src, dst = m.endpoints
    in_links = tuple(
        InLink(int(links.tx[k]), int(links.channel[links.tx[k]]), float(links.direct_gain[k]), float(m.sinr[k]),
               float(m.interference_w[k]), float(m.load_bps[k]), m.link_sessions[k])
        for k in np.flatnonzero(links.rx == index)
    )
    out_links = tuple(
        OutLink(int(links.rx[k]), float(links.direct_gain[k]), float(m.sinr[k]), float(m.load_bps[k]),
                m.link_sessions[k])
        for k in np.flatnonzero(links.tx == index)
    )
    heard = np.flatnonzero(hears[:, index])
    next_hop = {s: int(state.next_hop[s, index]) for s, path in enumerate(m.paths)
                if path is not None and index in path[:-1]}
    return NodeInputs(
        index=index, step=step, tx_power_w=float(power_w[index]), p_min_w=float(p_limits_w[0][index]),
        p_max_w=float(p_limits_w[1][index]), position_m=state.positions_m[index].copy(),
        channel=int(links.channel[index]), noise_w=float(state.noise_w), received_power_w=m.received_w[index].copy(),
        in_links=in_links, out_links=out_links,
        neighbor_gain={int(j): float(state.gain[j, index]) for j in heard},
        next_hop=next_hop,
        source_rate_bps={int(s): float(rates_bps[s]) for s in np.flatnonzero(src == index) if state.session_active[s]},
        destination_of=tuple(int(s) for s in np.flatnonzero(dst == index) if state.session_active[s]),
        max_speed_mps=float(scenario.flight.max_speed_mps), period_s=float(scenario.control_period_s),
        inbox=inbox,
        ack_path_price={s: q for s, (q, _) in (ack or {}).items() if src[s] == index},
        ack_hops={s: h for s, (_, h) in (ack or {}).items() if src[s] == index},
    )


def evaluate(directive: Directive, scenario: Scenario, links: LinkSet, power_w: np.ndarray,
             rates_bps: np.ndarray) -> tuple[float, float, float]:
    """(objective, delivered objective, max violation) on the exact model (see DistributedTrace)."""
    sinr = links.sinr(power_w)
    if directive.objective == "min_power":
        gamma = 10.0 ** (float(directive.constraint("min_sinr_db", default=0.0)) / 10.0)
        total = float(np.sum(power_w[links.transmitters]))
        return total, total, float(max(0.0, np.max((gamma - sinr) / gamma)))
    cap = shannon_capacity_bps(sinr, fit_gap(scenario.channel).gap_linear, scenario.channel)
    load = links.routing @ rates_bps
    ratio = np.where(load > 0, np.minimum(1.0, cap / np.maximum(load, 1e-300)), 1.0)
    active = np.flatnonzero(links.routing.sum(axis=0) > 0)
    delivered = np.array([rates_bps[s] * np.min(ratio[links.routing[:, s] > 0]) for s in active])
    if directive.objective == "max_sum_rate":
        objective, delivered_obj = float(np.sum(rates_bps[active])), float(np.sum(delivered))
    else:
        objective = float(np.sum(np.log(rates_bps[active])))
        delivered_obj = float(np.sum(np.log(np.maximum(delivered, 1e-300))))
    return objective, delivered_obj, float(max(0.0, np.max(load / np.maximum(cap, 1e-300) - 1.0)))


def run_distributed(directive: Directive, scenario: Scenario, state: NetworkState, roles: Sequence[NodeRole], *,
                    iterations: int, message_loss: float = 0.0, seed: int = 0,
                    solvers: Sequence[NodeSolver] | None = None, initial_power_w: np.ndarray | None = None,
                    initial_rates_bps: np.ndarray | None = None, control_range_db: float = MESSAGE_RANGE_SNR_DB,
                    **options) -> DistributedTrace:
    """Run ``iterations`` synchronous control iterations of the node programs of ``roles``.

    ``roles[i]`` is node i's role (index order of the scenario). ``solvers`` overrides the programs
    (default: ``make_node_solver(directive, role, scenario, **options)`` per node). Powers start at
    ``initial_power_w`` (default p_max), source rates at ``initial_rates_bps`` (default the
    network's initial rate). ``control_range_db``: the SNR at full power down to which a neighbor
    hears a control broadcast (a transmitter prices only the interference it causes at receivers
    it hears). Motion setpoints are applied as the new positions (gains are
    recomputed with the scenario's radio model and the same shadowing ``seed``); next-hop decisions
    replace the node's column of the routing table.
    """
    n = scenario.num_nodes
    if len(roles) != n:
        raise ValueError(f"need one role per node ({n}); got {len(roles)}")
    src, _ = scenario.session_endpoints()
    num_s = len(src)
    p_limits = power_limits_w(directive, scenario)
    programs = list(solvers) if solvers is not None else [
        make_node_solver(directive, role, scenario, **options) for role in roles]
    air = Broadcasts(n, message_loss, np.random.default_rng(seed))
    power = np.array(p_limits[1] if initial_power_w is None else initial_power_w, dtype=float)
    rates = np.full(num_s, scenario.network.initial_rate_bps) if initial_rates_bps is None else \
        np.array(initial_rates_bps, dtype=float)
    rate_lo = np.array([s.min_rate_bps for s in scenario.sessions])
    rate_hi = np.array([s.max_rate_bps for s in scenario.sessions])
    rates = np.clip(rates, rate_lo, rate_hi)
    links = LinkSet.from_state(state, scenario)
    hears = message_neighbors(state, p_limits[1], control_range_db)
    rec: dict[str, list] = {k: [] for k in ("p", "r", "obj", "dobj", "viol", "t", "ts", "nh", "pos")}
    failures: list[tuple[int, int, str]] = []
    last_messages = None
    for it in range(iterations):
        t0 = time.perf_counter()
        inputs = []
        measured = Measurements.take(state, links, scenario, power, rates)
        ack = ack_feedback(measured, programs[0].layout, last_messages)
        for i in range(n):
            got = {int(j): air.payloads[int(air.newest[i, j])][j].astype(float) for j in air.senders_heard_by(i)}
            inputs.append(build_inputs(i, state, links, scenario, power, rates, p_limits, hears, got, it, measured,
                                       ack))
        t1 = time.perf_counter()
        results: list[tuple[NodeSolution, np.ndarray]] = [prog.step(inp) for prog, inp in zip(programs, inputs,
                                                                                                strict=True)]
        solve_time = time.perf_counter() - t1
        messages = np.stack([msg for _, msg in results])
        last_messages = messages
        new_power = power.copy()
        new_hop = state.next_hop.copy()
        new_pos = state.positions_m.copy()
        for i, (sol, _) in enumerate(results):
            if sol.failed:
                failures.append((it, i, sol.status))
            new_power[i] = sol.power_w
            for s, r in sol.rates_bps.items():
                rates[s] = float(np.clip(r, rate_lo[s], rate_hi[s]))
            for s, nh in sol.next_hop.items():
                new_hop[s, i] = nh
            if sol.position_setpoint_m is not None:
                new_pos[i] = sol.position_setpoint_m
        power = np.clip(new_power, p_limits[0], p_limits[1])
        moved = not np.array_equal(new_pos, state.positions_m)
        rerouted = not np.array_equal(new_hop, state.next_hop)
        if moved or rerouted:
            if moved:
                fresh = NetworkState.from_scenario(scenario, seed=seed, positions_m=new_pos, next_hop=new_hop)
                state = NetworkState(fresh.positions_m, fresh.gain, fresh.noise_w, fresh.next_hop,
                                     state.session_active)
                hears = message_neighbors(state, p_limits[1], control_range_db)
            else:
                state = NetworkState(state.positions_m, state.gain, state.noise_w, new_hop, state.session_active)
            links = LinkSet.from_state(state, scenario)
        air.send(it, messages.astype(np.float32), hears)
        obj, dobj, viol = evaluate(directive, scenario, links, power, rates)
        rec["p"].append(power.copy())
        rec["r"].append(rates.copy())
        rec["obj"].append(obj)
        rec["dobj"].append(dobj)
        rec["viol"].append(viol)
        rec["ts"].append(solve_time)
        rec["nh"].append(state.next_hop.copy())
        rec["pos"].append(state.positions_m.copy())
        rec["t"].append(time.perf_counter() - t0)
    return DistributedTrace(
        objective_name=directive.objective, power_w=np.array(rec["p"]), rates_bps=np.array(rec["r"]),
        objective=np.array(rec["obj"]), delivered_objective=np.array(rec["dobj"]), violation=np.array(rec["viol"]),
        iteration_time_s=np.array(rec["t"]), solver_time_s=np.array(rec["ts"]), next_hop=np.array(rec["nh"]),
        positions_m=np.array(rec["pos"]), failures=failures,
    )


def gap_metric(objective: float, optimum: float, num_sessions: int) -> float:
    """δ = exp((U* − U)/S) − 1: the geometric-mean rate shortfall (MATH.md §3)."""
    return math.exp((optimum - objective) / num_sessions) - 1.0
