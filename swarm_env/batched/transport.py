"""AIMD source rates for B worlds: `swarm_env.network.transport.next_source_rates` with a leading
world axis, on the same loss rule and AIMD step (`loss_from_drops`, `aimd_step`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from swarm_env.batched.flow import BatchedFlowResult
from swarm_env.errors import ActionError, SwarmEnvError, field_error
from swarm_env.network._checks import node_indices, nonnegative_array
from swarm_env.network.transport import AimdParams, aimd_step, loss_from_drops


def next_source_rates_batched(rate_bps: ArrayLike, flow: BatchedFlowResult, sources: ArrayLike,
                              params: AimdParams, controller_rate_bps: ArrayLike | None = None) -> np.ndarray:
    """(B, S) next period's rates: AIMD on each world's loss signal; a finite controller rate wins,
    NaN leaves the session to AIMD."""
    b_count, s_count, n = flow.queues_bits.shape
    rates = nonnegative_array(rate_bps, (b_count, s_count), "rate_bps")
    src = node_indices(sources, n, "sources")
    if src.size != s_count:
        raise field_error("sources.shape", src.shape, f"({s_count},), one per session", SwarmEnvError)
    constants = params.arrays(s_count)
    source_queue = flow.queues_bits[:, np.arange(s_count), src]
    lost = loss_from_drops(flow.dropped_bits, source_queue, constants["queue_threshold_bits"])
    stepped = aimd_step(rates, lost, constants)
    if controller_rate_bps is None:
        return stepped
    given = np.asarray(controller_rate_bps, dtype=float)
    if given.shape != (b_count, s_count):
        raise field_error("source_rate_bps.shape", given.shape, f"({b_count}, {s_count})", ActionError)
    bad = ~np.isnan(given) & ~(np.isfinite(given) & (given >= 0))
    if bad.any():
        k, s = (int(v) for v in np.argwhere(bad)[0])
        raise field_error(f"source_rate_bps[{k}, {s}]", float(given[k, s]),
                          "a finite number >= 0, or NaN for 'not set'", ActionError)
    return np.where(np.isnan(given), stepped, given)
