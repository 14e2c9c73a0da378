"""The fluid data plane of `swarm_env.network.flow.advance_flow` over a batch of B worlds.

The model is `advance_flow`'s (its module docstring). Only the layout differs: every (world,
session, node) queue is held in one (B, S, N) array.
- The sub-step loop is the single world's compiled kernel (`swarm_env.network.flow_kernel`), run
  world by world.
- The link totals sum over senders in the single world's order: sessions ascending.
- The forwarding mask is `routable_mask` on the (B·S, N) table.
So world k of the result equals `advance_flow` on world k's inputs (tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from swarm_env.errors import ActionError, SwarmEnvError, field_error
from swarm_env.network._checks import integral_array, node_indices, nonnegative_array
from swarm_env.network.flow import MIN_LINK_RATE_BPS, FlowStepResult, check_flow_options, check_substep_count
from swarm_env.network.flow_kernel import run_substeps
from swarm_env.network.routing import NO_HOP, routable_mask


@dataclass(frozen=True)
class BatchedFlowResult:
    """What one control period did in every world: `FlowStepResult`'s fields with a leading world axis."""

    queues_bits: np.ndarray  # (B, S, N)
    offered_bits: np.ndarray  # (B, S)
    delivered_bits: np.ndarray  # (B, S)
    transmitted_bits: np.ndarray  # (B, S, N)
    dropped_bits: np.ndarray  # (B, S, N)
    airtime_by_session: np.ndarray  # (B, S, N)
    airtime: np.ndarray  # (B, N)
    link_carried_bits: np.ndarray  # (B, N, N)
    dt_s: float

    @property
    def throughput_bps(self) -> np.ndarray:
        """(B, S) what each destination received, per second."""
        return self.delivered_bits / self.dt_s

    def world(self, k: int) -> FlowStepResult:
        """World k's result in the single data plane's form."""
        return FlowStepResult(
            queues_bits=self.queues_bits[k], offered_bits=self.offered_bits[k], delivered_bits=self.delivered_bits[k],
            transmitted_bits=self.transmitted_bits[k], dropped_bits=self.dropped_bits[k],
            airtime_by_session=self.airtime_by_session[k], airtime=self.airtime[k],
            link_carried_bits=self.link_carried_bits[k], dt_s=self.dt_s)


def validate_batched_next_hop(next_hop: ArrayLike, shape: tuple[int, int, int]) -> np.ndarray:
    """A (B, S, N) int64 table of whole numbers in -1..N-1 with no node naming itself, else an
    `ActionError` naming the entry, e.g. ``next_hop[2, 1, 3]``."""
    arr = np.asarray(next_hop)
    if arr.shape != shape:
        raise field_error("next_hop.shape", arr.shape, f"{shape} = (worlds, sessions, nodes)", ActionError)
    table = integral_array(arr, "next_hop", ActionError)
    n = shape[2]
    bad = (table < NO_HOP) | (table >= n)
    if bad.any():
        b, s, i = (int(v) for v in np.argwhere(bad)[0])
        raise field_error(f"next_hop[{b}, {s}, {i}]", int(table[b, s, i]),
                          f"-1 (no next hop) or a node index 0..{n - 1}", ActionError)
    self_loop = table == np.arange(n)
    if self_loop.any():
        b, s, i = (int(v) for v in np.argwhere(self_loop)[0])
        raise field_error(f"next_hop[{b}, {s}, {i}]", i, "any node but the node itself", ActionError)
    return table


def advance_flow_batched(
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
    n_substeps: int | ArrayLike = 10,
    airtime_rule: str = "proportional",
    airtime_cap: ArrayLike | None = None,
    attempt_dead_links: bool = False,
) -> BatchedFlowResult:
    """`advance_flow` for B worlds of one scenario (shared sources and destinations).

    Shapes: queues and next hops (B, S, N), link rates (B, N, N), offered rates and activity (B, S),
    buffers broadcastable to (B, S, N), the airtime cap (B, N). ``n_substeps``: one count for every
    world or one per world (B,).
    """
    queues_in = np.asarray(queues_bits, dtype=float)
    if queues_in.ndim != 3:
        raise field_error("queues_bits.shape", queues_in.shape, "(B, S, N) = (worlds, sessions, nodes)",
                          SwarmEnvError)
    b_count, s_count, n = queues_in.shape
    queues = nonnegative_array(queues_in, (b_count, s_count, n), "queues_bits")
    link_rate = nonnegative_array(link_rate_bps, (b_count, n, n), "link_rate_bps", copy=False)
    table = validate_batched_next_hop(next_hop, (b_count, s_count, n))
    src = node_indices(sources, n, "sources")
    dst = node_indices(destinations, n, "destinations")
    for field, arr in (("sources", src), ("destinations", dst)):
        if arr.size != s_count:
            raise field_error(f"{field}.shape", arr.shape, f"({s_count},), one per session", SwarmEnvError)
    same = np.flatnonzero(src == dst)
    if same.size:
        s = int(same[0])
        raise field_error(f"destinations[{s}]", int(dst[s]), f"a node other than the source {int(src[s])}",
                          SwarmEnvError)
    offered = nonnegative_array(offered_bps, (b_count, s_count), "offered_bps")
    active = np.asarray(session_active)
    if active.shape != (b_count, s_count) or active.dtype != bool:
        raise field_error("session_active", f"{active.dtype}{active.shape}",
                          f"a bool array of shape ({b_count}, {s_count})", SwarmEnvError)
    buffer = nonnegative_array(buffer_bits, (b_count, s_count, n), "buffer_bits", allow_inf=True, copy=False)
    substeps = _substep_counts(n_substeps, b_count)
    check_flow_options(dt_s, int(substeps.min(initial=1)), airtime_rule, attempt_dead_links)
    s_idx = np.arange(s_count)
    held = queues[:, s_idx, dst] > 0
    if held.any():
        b, s = (int(v) for v in np.argwhere(held)[0])
        raise field_error(f"queues_bits[{b}, {s}, {int(dst[s])}]", float(queues[b, s, dst[s]]),
                          "0 (a destination absorbs its session's traffic)", SwarmEnvError)
    cap = np.ones((b_count, n)) if airtime_cap is None else np.clip(
        nonnegative_array(airtime_cap, (b_count, n), "airtime_cap"), 0.0, 1.0)

    forwards = routable_mask(table.reshape(b_count * s_count, n), np.tile(dst, b_count)).reshape(table.shape)
    forwards[:, s_idx, dst] = False
    hop = np.where(forwards, table, 0)
    worlds = np.arange(b_count)[:, None, None]
    rate = np.where(forwards, link_rate[worlds, np.arange(n), hop], 0.0)  # (B, S, N) bit/s
    can_send = rate >= MIN_LINK_RATE_BPS
    attempts_dead = forwards & ~can_send if attempt_dead_links else np.zeros_like(can_send)
    rate = np.where(can_send, rate, 0.0)
    tau_s = dt_s / substeps  # (B,)
    injected_bits = np.where(active, offered, 0.0) * tau_s[:, None]  # (B, S) per sub-step
    if airtime_rule == "proportional":
        weight = np.where(can_send, np.where(active, offered, 0.0)[..., None] / np.where(can_send, rate, 1.0), 0.0)
    else:
        weight = can_send.astype(float)
    return _substeps(queues, hop, can_send, rate, tau_s, weight, injected_bits, src, dst, buffer, cap,
                     substeps, attempts_dead, float(dt_s))


def _substep_counts(n_substeps: int | ArrayLike, b_count: int) -> np.ndarray:
    """(B,) int64 sub-step counts from one count or one per world, each a whole number >= 1."""
    if isinstance(n_substeps, (int, np.integer)) and not isinstance(n_substeps, bool):
        return np.full(b_count, check_substep_count(n_substeps), dtype=np.int64)
    arr = np.asarray(n_substeps)
    if arr.shape != (b_count,) or arr.dtype.kind not in "iu" or (arr < 1).any():
        raise field_error("n_substeps", n_substeps, f"an integer >= 1 or ({b_count},) such integers, one per world",
                          SwarmEnvError)
    return arr.astype(np.int64)


def _substeps(queues, hop, can_send, rate, tau_s, weight, injected_bits, src, dst, buffer, cap, n_substeps,
              attempts_dead, dt_s) -> BatchedFlowResult:
    b_count, _, n = queues.shape
    q, sent, dropped, airtime, offered_bits, delivered = run_substeps(
        queues, hop, can_send, rate, tau_s, weight, injected_bits, src, dst, buffer, cap, n_substeps, attempts_dead)
    airtime_by_session = airtime / n_substeps[:, None, None]
    links = ((np.arange(b_count)[:, None, None] * n + np.arange(n)) * n + hop).ravel()
    link_carried = np.bincount(links, weights=sent.ravel(), minlength=b_count * n * n).reshape(b_count, n, n)
    return BatchedFlowResult(
        queues_bits=q, offered_bits=offered_bits, delivered_bits=delivered, transmitted_bits=sent,
        dropped_bits=dropped, airtime_by_session=airtime_by_session,
        airtime=np.minimum(airtime_by_session.sum(axis=1), 1.0), link_carried_bits=link_carried, dt_s=dt_s)
