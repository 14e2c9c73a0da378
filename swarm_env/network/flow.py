"""Fluid data plane: per-session queues moved over time-shared radios, once per control period.

Model (one call = one control period of ``dt_s`` seconds):

* **Queues.** Node i keeps one queue per session s, ``queues_bits[s, i]``, bounded by
  ``buffer_bits[s, i]``. The source injects the offered rate while its session is active. An inactive
  session injects nothing, but the bits already queued keep draining. The destination absorbs what
  it receives, so its own queue stays 0.
* **Forwarding.** Node i forwards session s on link i → next_hop[s, i] at that link's goodput
  ``link_rate_bps[i, k]``, but only where the table leads from i to the destination
  (``routing.routable_mask``). On a broken or looping route, and on a link with rate 0, the traffic
  waits in its queue, and once the buffer is full it is dropped.
* **One radio per node, time-shared.** In each sub-step, node i splits its airtime (total ≤ 1) among
  its sessions. A session's *need* is the airtime it would take to send its whole backlog. The split
  is a weighted max-min fair water-fill over these needs. A session whose need fits under its fair
  level is served in full, and the rest of the airtime is shared in proportion to the weights. It
  is work-conserving: the radio idles only when every queue it can serve is empty. Two rules set
  the weights:

  - ``"proportional"`` (default): weight = the session's offered source rate / its link rate, i.e.
    the airtime it needs at its offered rate. An overloaded radio then scales every session it
    carries by the same factor, which is the fluid limit of one FIFO radio queue. The steady state
    at a single overloaded link shared by sessions that arrive at their offered rates is exactly
    MATH.md §1's r̂_s = r_s·g_l/load_l (``fluid_delivered_rate_bps``). On one path it is
    min(r_s, bottleneck). Where one node forwards several sessions over *different* links, the
    radio couples them: each is scaled by min(1, 1/Σ_s' r_s'/g_s'), which the per-link formula
    ignores. Where a session is throttled upstream of a shared link, the simulator frees the share it
    cannot use to the others, so its delivered rates are ≥ the formula's.
  - ``"max_min"``: equal weights, i.e. round-robin airtime. A light session gets all it needs, and
    the heavy ones split what remains equally.

  Sessions with weight 0 (offered rate 0, e.g. a stopped session that still has queued bits) get
  the airtime left over after the weighted pass. That leftover is shared equally.
* **Dead links.** A link slower than ``MIN_LINK_RATE_BPS`` carries nothing. By default its queue
  waits without taking airtime. With ``attempt_dead_links`` (random access: a radio cannot tell a
  dead link from a busy one, it only misses the acknowledgements) a backlogged queue on a routable
  dead link keeps attempting: it gets the airtime left over after the other queues (up to the
  radio's cap), sends nothing with it, and its radio counts as on the air for that time.
* **Several hops per period.** The period is cut into ``n_substeps`` equal sub-steps. Bits sent in a
  sub-step join the next node's queue at its end, so traffic advances one hop per sub-step. A path of
  H hops delivers its first bits in sub-step H, and after that it delivers every sub-step. Steady
  states do not depend on ``n_substeps``. Two conditions keep the discretization out of the
  results. First, ``n_substeps`` ≥ the longest path's hop count, so traffic crosses the network
  within a period. Second, every relay's buffer ≥ its inflow per sub-step (rate·dt_s/n_substeps),
  because the bits a relay receives in one sub-step sit in its buffer until the next one.

Per session, every period: offered + previous queue = delivered + dropped + new queue, up to
floating-point rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from swarm_env.errors import SwarmEnvError, field_error
from swarm_env.network._checks import node_indices, nonnegative_array, square_matrix
from swarm_env.network.flow_kernel import run_substeps
from swarm_env.network.routing import routable_mask, trace_session_paths, validate_next_hop

AIRTIME_RULES = ("proportional", "max_min")
# A link slower than this carries less than a thousandth of a bit per period: treat it as no link, so
# the GMSK cliff's astronomically small goodputs (1e-300 bit/s) never reach a division.
MIN_LINK_RATE_BPS = 1e-3


@dataclass(frozen=True)
class FlowStepResult:
    """What one control period of the data plane did. Arrays are read-only.

    Shapes: S sessions, N nodes. Bits are totals over the period, and airtime is a fraction of it.
    """

    queues_bits: np.ndarray  # (S, N) queue at the end of the period
    offered_bits: np.ndarray  # (S,) injected at the sources (0 for inactive sessions)
    delivered_bits: np.ndarray  # (S,) absorbed by the destinations
    transmitted_bits: np.ndarray  # (S, N) sent by node i for session s (a source's own traffic included)
    dropped_bits: np.ndarray  # (S, N) lost to buffer overflow at node i
    airtime_by_session: np.ndarray  # (S, N) fraction of the period node i's radio spent on session s
    airtime: np.ndarray  # (N,) total fraction of the period node i's radio transmitted, in [0, 1]
    link_carried_bits: np.ndarray  # (N, N) bits carried on link i -> k, all sessions together
    dt_s: float

    @property
    def throughput_bps(self) -> np.ndarray:
        """Per-session network throughput: what the destination received, per second."""
        return self.delivered_bits / self.dt_s

    @property
    def network_throughput_bps(self) -> float:
        return float(self.delivered_bits.sum() / self.dt_s)

    @property
    def transmitting(self) -> np.ndarray:
        """(N,) bool: the node's radio was on at some point this period. This decides who interferes."""
        return self.airtime > 0

    @property
    def dropped_bits_by_session(self) -> np.ndarray:
        return self.dropped_bits.sum(axis=1)

    @property
    def link_carried_bps(self) -> np.ndarray:
        return self.link_carried_bits / self.dt_s


def check_substep_count(n_substeps: object) -> int:
    """``n_substeps`` as an int, or an error naming it: a whole number >= 1."""
    if isinstance(n_substeps, bool) or not isinstance(n_substeps, (int, np.integer)) or n_substeps < 1:
        raise field_error("n_substeps", n_substeps, "an integer >= 1", SwarmEnvError)
    return int(n_substeps)


def check_flow_options(dt_s: object, n_substeps: object, airtime_rule: object, attempt_dead_links: object) -> None:
    """The data plane's scalar options, each checked with an error naming it (single and batched)."""
    if isinstance(dt_s, bool) or not isinstance(dt_s, (int, float, np.integer, np.floating)) or not (
        np.isfinite(dt_s) and dt_s > 0
    ):
        raise field_error("dt_s", dt_s, "a finite number > 0", SwarmEnvError)
    check_substep_count(n_substeps)
    if not isinstance(attempt_dead_links, (bool, np.bool_)):
        raise field_error("attempt_dead_links", attempt_dead_links, "True or False", SwarmEnvError)
    if airtime_rule not in AIRTIME_RULES:
        raise field_error("airtime_rule", airtime_rule, AIRTIME_RULES, SwarmEnvError)


def advance_flow(
    queues_bits: ArrayLike,
    next_hop: ArrayLike,
    link_rate_bps: ArrayLike,
    offered_bps: ArrayLike,
    sources: ArrayLike,
    destinations: ArrayLike,
    session_active: ArrayLike,
    buffer_bits: ArrayLike,
    dt_s: float,
    *,
    n_substeps: int = 10,
    airtime_rule: str = "proportional",
    airtime_cap: ArrayLike | None = None,
    attempt_dead_links: bool = False,
) -> FlowStepResult:
    """Advance the fluid data plane by one control period. See the module docstring for the model.

    ``link_rate_bps[i, k]`` is the goodput of link i → k while i transmits, and its diagonal is
    ignored. ``buffer_bits`` is a scalar or broadcastable to (S, N), and inf means unlimited.
    ``next_hop`` is checked like an action (``validate_next_hop``).
    ``airtime_cap`` (N,), optional: the most airtime each radio may use this period (a MAC's attempt
    limit, e.g. `swarm_env.network.mac.backoff_cap`); default 1 everywhere.
    ``attempt_dead_links``: a backlogged queue whose routable link is slower than
    ``MIN_LINK_RATE_BPS`` still takes the radio's leftover airtime, delivering nothing (see the
    module docstring); default False, such a queue waits silently.
    """
    link_rate = square_matrix(link_rate_bps, "link_rate_bps", copy=False)
    n = link_rate.shape[0]
    link_rate = nonnegative_array(link_rate, (n, n), "link_rate_bps", copy=False)
    queues_in = np.asarray(queues_bits, dtype=float)
    if queues_in.ndim != 2 or queues_in.shape[1] != n:
        allowed = f"(S, {n}) = (sessions, nodes)"
        raise field_error("queues_bits.shape", queues_in.shape, allowed, SwarmEnvError)
    s_count = queues_in.shape[0]
    queues = nonnegative_array(queues_in, (s_count, n), "queues_bits")
    table = validate_next_hop(next_hop, s_count, n)
    src = _per_session(node_indices(sources, n, "sources"), s_count, "sources")
    dst = _per_session(node_indices(destinations, n, "destinations"), s_count, "destinations")
    same = np.flatnonzero(src == dst)
    if same.size:
        s = int(same[0])
        allowed = f"a node other than the source {int(src[s])}"
        raise field_error(f"destinations[{s}]", int(dst[s]), allowed, SwarmEnvError)
    offered = nonnegative_array(offered_bps, (s_count,), "offered_bps")
    active = np.asarray(session_active)
    if active.shape != (s_count,) or active.dtype != bool:
        raise field_error("session_active", active, f"a bool array of shape ({s_count},)", SwarmEnvError)
    buffer = nonnegative_array(buffer_bits, (s_count, n), "buffer_bits", allow_inf=True, copy=False)
    check_flow_options(dt_s, n_substeps, airtime_rule, attempt_dead_links)
    s_idx = np.arange(s_count)
    held_at_destination = np.flatnonzero(queues[s_idx, dst] > 0)
    if held_at_destination.size:
        s = int(held_at_destination[0])
        raise field_error(
            f"queues_bits[{s}, {int(dst[s])}]",
            float(queues[s, dst[s]]),
            "0 (a destination absorbs its session's traffic)",
            SwarmEnvError,
        )

    # the most airtime each radio may take this period (a MAC's attempt limit; 1 = always allowed)
    cap = np.ones(n) if airtime_cap is None else np.clip(
        nonnegative_array(airtime_cap, (n,), "airtime_cap"), 0.0, 1.0)

    # What each queue can do this period: its link, that link's rate, and its weight for the radio.
    forwards = _forwarding_mask(table, dst)
    hop = np.where(forwards, table, 0)
    rate = np.where(forwards, np.take(link_rate.ravel(), hop + np.arange(n) * n), 0.0)  # (S, N) bit/s
    can_send = rate >= MIN_LINK_RATE_BPS
    # routable queues whose link delivers nothing: they attempt (and collide) only if asked to
    attempts_dead = forwards & ~can_send if attempt_dead_links else np.zeros_like(can_send)
    rate = np.where(can_send, rate, 0.0)
    tau_s = dt_s / n_substeps
    offered_now_bps = np.where(active, offered, 0.0)
    injected_bits = offered_now_bps * tau_s  # (S,) per sub-step
    if airtime_rule == "proportional":
        # the airtime each session would need at its offered rate
        weight = np.where(can_send, offered_now_bps[:, None] / np.where(can_send, rate, 1.0), 0.0)
    else:
        weight = can_send.astype(float)
    queues, transmitted, dropped, airtime_sum, offered_bits, delivered = run_substeps(
        queues, hop, can_send, rate, tau_s, weight, injected_bits, src, dst, buffer, cap, n_substeps, attempts_dead)
    airtime_by_session = airtime_sum / n_substeps
    # the links' totals, summed in session order as np.bincount over all (S, N) queues would: the
    # queues that sent nothing add only zeros (np.zeros leaves the untouched pages unallocated)
    sent = np.flatnonzero(transmitted)
    links, which = np.unique((sent % n) * n + hop.ravel()[sent], return_inverse=True)
    link_carried = np.zeros(n * n)
    link_carried[links] = np.bincount(which.reshape(-1), weights=transmitted.ravel()[sent], minlength=links.size)
    link_carried = link_carried.reshape(n, n)
    return FlowStepResult(
        queues_bits=_frozen(queues),
        offered_bits=_frozen(offered_bits),
        delivered_bits=_frozen(delivered),
        transmitted_bits=_frozen(transmitted),
        dropped_bits=_frozen(dropped),
        airtime_by_session=_frozen(airtime_by_session),
        airtime=_frozen(np.minimum(airtime_by_session.sum(axis=0), 1.0)),
        link_carried_bits=_frozen(link_carried),
        dt_s=float(dt_s),
    )


# the last table's forwarding mask: the env calls advance_flow up to three times a period on one table
_LAST_FORWARDING: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def _forwarding_mask(table: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(S, N) bool: i forwards session s (the table leads from i to the destination; not the destination)."""
    global _LAST_FORWARDING
    last = _LAST_FORWARDING
    if last is not None and np.array_equal(last[0], table) and np.array_equal(last[1], dst):
        return last[2]
    forwards = routable_mask(table, dst)
    forwards[np.arange(dst.size), dst] = False
    forwards.setflags(write=False)
    _LAST_FORWARDING = (table.copy(), dst.copy(), forwards)
    return forwards


def weighted_max_min_share(need: ArrayLike, weight: ArrayLike, capacity: ArrayLike = 1.0) -> np.ndarray:
    """Split ``capacity`` over the last axis. Each entry gets at most its need, max-min fair in ``weight``.

    First pass: every entry with weight > 0 gets min(need, θ·weight), where θ is the largest level
    that fits (a water-fill). Second pass: the capacity still left goes equally to the entries that
    still need some. This is what weight-0 entries live on. The result sums to min(capacity, Σ need).
    """
    need_arr = np.asarray(need, dtype=float)
    weights = np.broadcast_to(np.asarray(weight, dtype=float), need_arr.shape)
    cap = np.broadcast_to(np.asarray(capacity, dtype=float), need_arr.shape[:-1])
    share = _water_fill(need_arr, weights, cap)
    leftover = np.maximum(cap - share.sum(axis=-1), 0.0)
    residual = need_arr - share
    return share + _water_fill(residual, (residual > 0).astype(float), leftover)


def link_load_bps(
    rate_bps: ArrayLike, next_hop: ArrayLike, sources: ArrayLike, destinations: ArrayLike
) -> np.ndarray:
    """(N, N) offered load per link, Σ_s R_ls·r_s (MATH.md §1). Sessions with broken routes add nothing."""
    table = np.asarray(next_hop)
    n = table.shape[1]
    rates = nonnegative_array(rate_bps, (table.shape[0],), "rate_bps")
    load = np.zeros((n, n))
    for s, path in enumerate(trace_session_paths(table, sources, destinations)):
        if path is not None:
            load[path[:-1], path[1:]] += rates[s]
    return load


def fluid_delivered_rate_bps(
    rate_bps: ArrayLike,
    next_hop: ArrayLike,
    sources: ArrayLike,
    destinations: ArrayLike,
    link_goodput_bps: ArrayLike,
) -> np.ndarray:
    """MATH.md §1's closed-form delivered rate r̂_s = r_s·min_{l∈s} min(1, g_l / load_l).

    The controllers and the gap metric use it as the steady state of the data plane. A session whose
    route is broken delivers 0. ``advance_flow`` with the proportional rule reproduces it exactly at
    a single overloaded link that the sessions reach at their offered rates. The module docstring
    says where the two differ.
    """
    table = np.asarray(next_hop)
    n = table.shape[1]
    rates = nonnegative_array(rate_bps, (table.shape[0],), "rate_bps")
    goodput = nonnegative_array(link_goodput_bps, (n, n), "link_goodput_bps")
    load = link_load_bps(rates, table, sources, destinations)
    delivered = np.zeros(table.shape[0])
    for s, path in enumerate(trace_session_paths(table, sources, destinations)):
        if path is None or rates[s] == 0:
            continue
        g = goodput[path[:-1], path[1:]]
        carried = load[path[:-1], path[1:]]
        delivered[s] = rates[s] * float(np.min(np.minimum(1.0, g / carried)))
    return delivered


def _water_fill(need: np.ndarray, weight: np.ndarray, capacity: np.ndarray) -> np.ndarray:
    """min(need, θ·weight) per entry, with θ per row chosen so that the row uses min(capacity, Σ need).

    Rows are independent. Entries with weight 0 get nothing. Weights are scaled to a row maximum of 1,
    and the fit test is written without division, so tiny or subnormal weights cannot overflow θ.
    """
    wmax = weight.max(axis=-1, keepdims=True) if weight.shape[-1] else np.zeros((*weight.shape[:-1], 1))
    w = np.divide(weight, wmax, out=np.zeros_like(weight), where=wmax > 0)
    share = np.zeros_like(need)
    open_ = (w > 0) & (need > 0)
    remaining = np.array(capacity, dtype=float, copy=True)
    for _ in range(need.shape[-1] + 1):
        wsum = np.where(open_, w, 0.0).sum(axis=-1, keepdims=True)
        # need <= θ·w with θ = remaining / wsum, multiplied out
        fits = open_ & (need * wsum <= remaining[..., None] * w)
        if not fits.any():
            break
        share = np.where(fits, need, share)
        remaining = np.maximum(remaining - np.where(fits, need, 0.0).sum(axis=-1), 0.0)
        open_ &= ~fits
    wsum = np.where(open_, w, 0.0).sum(axis=-1, keepdims=True)
    fraction = np.divide(w, wsum, out=np.zeros_like(w), where=open_ & (wsum > 0))
    return np.where(open_, remaining[..., None] * fraction, share)


def _per_session(arr: np.ndarray, s_count: int, field: str) -> np.ndarray:
    if arr.size != s_count:
        raise field_error(f"{field}.shape", arr.shape, f"({s_count},), one per session", SwarmEnvError)
    return arr


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr
