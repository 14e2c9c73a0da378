"""All node programs of one iteration at once: the vectorized twin of `run_distributed` for rate problems.

`run_distributed` runs every node's `LogRateSolver` one after another on the node's own `NodeInputs`,
which is what a node does, but costs ~1 ms of Python per node and, through the N×N×size inbox of the
message channel, gigabytes at 1 000 nodes. ``run_batch`` runs the *same* per-node updates
(`decomposition.solvers.scale_dynamics`: each receiver's anchor and price of every in-link, each
transmitter's power step from the ψ and m its neighbors broadcast, each source's rate from its ACK
path price) as array operations over links and nodes, with the harness's message semantics kept
exactly: a broadcast reaches only the nodes in control range, one iteration late, dropped with the
seeded probability (the same random draws as `swarm_env.messages.MessageChannel`), the newest
message per sender kept, and every value on the air rounded to float32. A node still uses only what
it measured and what its neighbors sent it: the arrays are indexed by (node, link it hears about).
`tests/decomposition/test_decomposition_batch.py` checks it against `run_distributed` iteration by
iteration. Scope: ``max_log_rate`` over the physical and/or transport layers (fixed routes and
positions), the programs' ``dynamics="scale"``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from decomposition.broadcasts import Broadcasts
from decomposition.directive import Directive
from decomposition.roles import NodeRole
from decomposition.runtime import (
    MESSAGE_RANGE_SNR_DB,
    DistributedTrace,
    evaluate,
    message_neighbors,
    power_limits_w,
)
from decomposition.solvers import scale_dynamics as sd
from decomposition.solvers.log_rate import LAMBDA_CEIL, LAMBDA_FLOOR
from decomposition.state import LinkSet, NetworkState
from swarm_env.radio.capacity import fit_gap
from swarm_env.radio.sinr import channel_leakage_matrix
from swarm_env.scenario import Scenario

OPTIONS = {"price_gain": sd.PRICE_GAIN, "anchor_smoothing": sd.ANCHOR_SMOOTHING, "power_gain": sd.POWER_GAIN,
           "rate_hops_gain": sd.RATE_HOPS_GAIN, "price_ceiling": sd.PRICE_CEILING,
           "extrapolation": sd.EXTRAPOLATION, "price_catch_up": sd.PRICE_CATCH_UP, "price_floor": 1e-3,
           "hop_hint": 3}
LAYERS = ("physical", "transport")


def _check(directive: Directive, options: dict) -> dict:
    if directive.objective != "max_log_rate" or not set(directive.layers) <= set(LAYERS):
        raise ValueError(f"directive: got {directive.objective!r} over {tuple(directive.layers)}; allowed for "
                         f"run_batch: 'max_log_rate' over a subset of {LAYERS} (use run_distributed for the others)")
    unknown = sorted(set(options) - set(OPTIONS))
    if unknown:
        raise ValueError(f"options: unknown {unknown}; allowed: {', '.join(OPTIONS)}")
    return {**OPTIONS, **options}


class _Air:
    """The per-link fields the rate programs read (λ, ψ, m of each in-link slot) of every broadcast,
    delivered by `Broadcasts` exactly as `run_distributed` delivers whole messages."""

    def __init__(self, n: int, hears: np.ndarray, loss: float, rng: np.random.Generator) -> None:
        self.hears = hears
        self.broadcasts = Broadcasts(n, loss, rng)

    def send(self, step: int, psi: np.ndarray, m: np.ndarray) -> None:
        self.broadcasts.send(step, (psi.astype(np.float32), m.astype(np.float32)), self.hears)

    def read(self, field: int, reader: np.ndarray, sender: np.ndarray, link: np.ndarray) -> np.ndarray:
        """Field ``field`` (0: ψ, 1: m) of ``link``'s slot in ``sender``'s newest message at ``reader``
        (0 where it holds none)."""
        step = self.broadcasts.newest[reader, sender]
        out = np.zeros(len(link))
        for s in np.unique(step[step >= 0]):
            pick = step == s
            out[pick] = self.broadcasts.payloads[int(s)][field][link[pick]]
        return out


def run_batch(directive: Directive, scenario: Scenario, state: NetworkState, roles: Sequence[NodeRole], *,
              iterations: int, message_loss: float = 0.0, seed: int = 0, initial_power_w: np.ndarray | None = None,
              initial_rates_bps: np.ndarray | None = None, control_range_db: float = MESSAGE_RANGE_SNR_DB,
              **options: float) -> DistributedTrace:
    """``iterations`` synchronous iterations of every node's rate program, vectorized (module docstring)."""
    opt = _check(directive, options)
    n = scenario.num_nodes
    if len(roles) != n:
        raise ValueError(f"roles: need one per node ({n}); got {len(roles)}")
    if not (isinstance(iterations, int) and iterations >= 1):
        raise ValueError(f"iterations: got {iterations!r}; allowed: an integer >= 1")
    links = LinkSet.from_state(state, scenario)
    ch = scenario.channel
    gap = fit_gap(ch).gap_linear
    width, rb = ch.capacity_bandwidth_hz, ch.raw_bit_rate_bps
    zeta = channel_leakage_matrix(ch.num_channels, ch.adjacent_channel_leakage)
    p_lo, p_hi = power_limits_w(directive, scenario)
    routing = links.routing
    num_s, num_l = routing.shape[1], links.num_links
    r_lo = np.array([s.min_rate_bps for s in scenario.sessions], dtype=float)
    r_hi = np.array([s.max_rate_bps for s in scenario.sessions], dtype=float)
    power = np.array(p_hi if initial_power_w is None else initial_power_w, dtype=float)
    rates = np.full(num_s, scenario.network.initial_rate_bps) if initial_rates_bps is None else \
        np.array(initial_rates_bps, dtype=float)
    rates = np.clip(rates, r_lo, r_hi)
    hears = message_neighbors(state, p_hi, control_range_db)  # [sender, receiver]
    air = _Air(n, hears, message_loss, np.random.default_rng(seed))

    # who runs what: the same switches make_node_solver derives from the roles
    powered = np.zeros(n, dtype=bool)
    if directive.optimizes("physical"):
        powered[[r.index for r in roles if r.optimizes_power]] = True
    powered &= np.isin(np.arange(n), links.tx)
    sourced = np.zeros(num_s, dtype=bool)
    if directive.optimizes("transport"):
        for r in roles:
            for s in r.optimizes_rate:
                sourced[s] = True
    active_s = routing.sum(axis=0) > 0
    hops = routing.sum(axis=0)
    sourced &= active_s
    # receivers keep at most S in-link slots, in link order (as build_inputs lists them)
    order = np.argsort(links.rx, kind="stable")
    first = np.searchsorted(links.rx[order], links.rx[order])  # where each receiver's run starts
    slot_rank = np.empty(num_l, dtype=int)
    slot_rank[order] = np.arange(num_l) - first
    in_slot = slot_rank < num_s
    floors = np.where(routing > 0, r_lo[None, :], np.inf).min(axis=1)
    ceiling = np.where(np.isfinite(floors) & (floors > 0), opt["price_ceiling"] / np.where(floors > 0, floors, 1.0),
                       LAMBDA_CEIL)
    ceiling = np.minimum(ceiling, LAMBDA_CEIL)
    # (reader i, link l) pairs: i hears rx(l), i ≠ rx(l); own pairs (tx(l) = i) carry ψ, the others m·ζ·G
    reader, link = np.nonzero(hears[links.rx, :].T & in_slot[None, :])
    keep = reader != links.rx[link]
    reader, link = reader[keep], link[keep]
    own_pair = links.tx[link] == reader
    weight = state.gain[links.rx[link], reader] * zeta[links.channel[reader], links.channel[links.tx[link]]]

    lam = log_anchor = np.zeros(num_l)
    lam_sent: np.ndarray | None = None
    previous: tuple[np.ndarray, np.ndarray] | None = None
    log_lo, log_hi = np.log(p_lo), np.log(p_hi)
    rec: dict[str, list] = {k: [] for k in ("p", "r", "obj", "dobj", "viol", "t", "ts")}
    failures: list[tuple[int, int, str]] = []
    for it in range(iterations):
        t0 = time.perf_counter()
        sinr = links.sinr(power)
        interference = links.noise_w + links.cross_gain @ power
        load = routing @ rates
        # receivers: anchor, surrogate capacity, price, ψ and m of every in-link
        log_z = np.log(np.maximum(sinr, sd.TINY) / gap)
        # the links are fixed, so every receiver first sees its in-links at iteration 0
        log_anchor = log_z if it == 0 else sd.anchor_update(log_anchor, log_z, opt["anchor_smoothing"])
        alpha, beta = sd.scale_weights(log_anchor)
        cap = sd.surrogate_capacity(log_z, alpha, beta, width, rb)
        natural = 1.0 / (opt["hop_hint"] * cap)  # the price of a sole bottleneck on an H-hop path
        lam = natural if it == 0 else sd.price_update(lam, load, cap, opt["price_gain"], 0.0, math.inf,
                                                      opt["price_catch_up"] * natural)
        lam = np.minimum(np.maximum(lam, np.maximum(opt["price_floor"] * natural, LAMBDA_FLOOR)), ceiling)
        psi = lam * sd.surrogate_slope(alpha, cap, width, rb)
        m = psi / interference
        # sources: rate step from the ACK path price of the last iteration's stamps
        new_rates = rates.copy()
        if lam_sent is not None:
            q = routing.T @ lam_sent
            ok = sourced & (q > 0.0)
            new_rates[ok] = sd.rate_update(rates[ok], q[ok], 1.0, r_lo[ok], r_hi[ok],
                                           sd.hop_damping(hops[ok], opt["rate_hops_gain"]))
        # transmitters: A (own ψ) and B (Σ m·ζ·G) from the newest messages they hold, then the step
        new_power = power.copy()
        psi_heard = air.read(0, reader, links.rx[link], link)
        m_heard = air.read(1, reader, links.rx[link], link)
        own = np.bincount(reader[own_pair], weights=psi_heard[own_pair], minlength=n)
        price = np.bincount(reader[~own_pair], weights=(m_heard * weight)[~own_pair], minlength=n)
        a_used, b_used = own, price
        if previous is not None:
            a_used = sd.extrapolate(own, previous[0], opt["extrapolation"])
            b_used = sd.extrapolate(price, previous[1], opt["extrapolation"])
        previous = (own, price)  # only the powered nodes' entries are ever used
        stepped_y = sd.power_step(np.log(power), a_used, b_used, opt["power_gain"], log_lo, log_hi)
        new_power[powered] = np.exp(stepped_y[powered])
        bad = ~np.isfinite(new_power)
        for i in np.flatnonzero(bad):
            failures.append((it, int(i), "failed: FloatingPointError: non-finite value in the node update"))
        new_power[bad] = power[bad]
        bad_r = ~np.isfinite(new_rates)
        new_rates[bad_r] = rates[bad_r]
        solve_time = time.perf_counter() - t0
        air.send(it, psi, m)
        lam_sent = lam.copy()
        power = np.clip(new_power, p_lo, p_hi)
        rates = np.clip(new_rates, r_lo, r_hi)
        obj, dobj, viol = evaluate(directive, scenario, links, power, rates)
        for key, value in (("p", power.copy()), ("r", rates.copy()), ("obj", obj), ("dobj", dobj), ("viol", viol),
                           ("ts", solve_time)):
            rec[key].append(value)
        rec["t"].append(time.perf_counter() - t0)
    t_count = len(rec["obj"])
    return DistributedTrace(
        objective_name=directive.objective, power_w=np.array(rec["p"]), rates_bps=np.array(rec["r"]),
        objective=np.array(rec["obj"]), delivered_objective=np.array(rec["dobj"]), violation=np.array(rec["viol"]),
        iteration_time_s=np.array(rec["t"]), solver_time_s=np.array(rec["ts"]),
        next_hop=np.broadcast_to(state.next_hop, (t_count, *state.next_hop.shape)).copy(),
        positions_m=np.broadcast_to(state.positions_m, (t_count, *state.positions_m.shape)).copy(),
        failures=failures,
    )
