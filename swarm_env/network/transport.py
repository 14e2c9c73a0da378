"""TCP-like source rates. A controller can set a session's rate directly, and AIMD runs wherever none is set.

Each control period, session s's source rate follows additive increase, multiplicative decrease:
on a loss signal r ← max(r_min, β·r), otherwise r ← min(r_max, r + a). The loss signal is any
buffer drop of session s anywhere on the network this period, or its source queue above a threshold
(the fluid stand-in for a timeout or a growing RTT). Everything is vectorized over sessions and
deterministic.

A controller sets rates with a (S,) array in which NaN means "not set". Where a rate is set, it
applies as given. Elsewhere AIMD continues from the rate the session used last period, so handing a
session back to AIMD continues smoothly from where the controller left it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from swarm_env.errors import ActionError, SwarmEnvError, field_error
from swarm_env.network._checks import node_indices, nonnegative_array
from swarm_env.network.flow import FlowStepResult

PerSession = float | tuple[float, ...]


@dataclass(frozen=True)
class AimdParams:
    """AIMD constants. Each is one number for all sessions or a tuple with one value per session."""

    increase_bps: PerSession = 5_000.0  # additive increase a, bit/s per period
    decrease_factor: PerSession = 0.5  # β in (0, 1): the rate is multiplied by β on a loss
    min_rate_bps: PerSession = 1_000.0
    max_rate_bps: PerSession = 250_000.0  # the GMSK raw bit rate
    queue_threshold_bits: PerSession = math.inf  # source queue above this counts as a loss

    def arrays(self, num_sessions: int, prefix: str = "aimd") -> dict[str, np.ndarray]:
        """The constants broadcast to (S,), checked. A failure raises SwarmEnvError naming the field."""
        shape = (num_sessions,)
        out = {
            name: nonnegative_array(getattr(self, name), shape, f"{prefix}.{name}", allow_inf=inf_ok)
            for name, inf_ok in (
                ("increase_bps", False),
                ("decrease_factor", False),
                ("min_rate_bps", False),
                ("max_rate_bps", True),
                ("queue_threshold_bits", True),
            )
        }
        beta = out["decrease_factor"]
        bad = np.flatnonzero(~((beta > 0) & (beta < 1)))
        if bad.size:
            raise field_error(f"{prefix}.decrease_factor", self.decrease_factor, "numbers in (0, 1)")
        inverted = np.flatnonzero(out["min_rate_bps"] > out["max_rate_bps"])
        if inverted.size:
            allowed = f"<= max_rate_bps ({self.max_rate_bps})"
            raise field_error(f"{prefix}.min_rate_bps", self.min_rate_bps, allowed)
        return out

    def validate(self, num_sessions: int = 1, prefix: str = "aimd") -> None:
        self.arrays(num_sessions, prefix)


def loss_signal(
    dropped_bits: ArrayLike, source_queue_bits: ArrayLike, queue_threshold_bits: ArrayLike = math.inf
) -> np.ndarray:
    """(S,) bool: session s lost bits anywhere this period, or its source queue is above the threshold."""
    dropped = np.asarray(dropped_bits, dtype=float)
    queue = np.asarray(source_queue_bits, dtype=float)
    if dropped.ndim != 2 or dropped.shape[0] != queue.shape[0]:
        raise field_error("dropped_bits.shape", dropped.shape, f"({queue.shape[0]}, N)", SwarmEnvError)
    return loss_from_drops(dropped, queue, queue_threshold_bits)


def loss_from_drops(dropped_bits: np.ndarray, source_queue_bits: np.ndarray,
                    queue_threshold_bits: ArrayLike) -> np.ndarray:
    """The loss rule on checked arrays, (..., S, N) drops and (..., S) queues: leading axes (a batch
    of worlds) broadcast."""
    return (dropped_bits.sum(axis=-1) > 0) | (source_queue_bits > np.asarray(queue_threshold_bits, dtype=float))


def aimd_update(rate_bps: ArrayLike, loss: ArrayLike, params: AimdParams) -> np.ndarray:
    """Next period's AIMD rates: ×β where ``loss``, +a elsewhere, then clipped to [r_min, r_max]."""
    rates = np.asarray(rate_bps, dtype=float)
    lost = np.asarray(loss, dtype=bool)
    if rates.ndim != 1 or lost.shape != rates.shape:
        raise field_error("loss.shape", lost.shape, f"{rates.shape}, one flag per session", SwarmEnvError)
    rates = nonnegative_array(rates, rates.shape, "rate_bps")
    return aimd_step(rates, lost, params.arrays(rates.size))


def aimd_step(rates: np.ndarray, lost: np.ndarray, constants: dict[str, np.ndarray]) -> np.ndarray:
    """×β where lost, +a elsewhere, clipped, on checked (..., S) arrays with `AimdParams.arrays`'s
    (S,) constants: leading axes (a batch of worlds) broadcast."""
    stepped = np.where(lost, constants["decrease_factor"] * rates, rates + constants["increase_bps"])
    return np.clip(stepped, constants["min_rate_bps"], constants["max_rate_bps"])


def controller_rate_mask(controller_rate_bps: ArrayLike | None, num_sessions: int) -> np.ndarray:
    """(S,) bool: true where the controller set a rate (a finite value), false where it left NaN."""
    if controller_rate_bps is None:
        return np.zeros(num_sessions, dtype=bool)
    rates = _controller_rates(controller_rate_bps, num_sessions)
    return ~np.isnan(rates)


def resolve_source_rates(controller_rate_bps: ArrayLike | None, aimd_rate_bps: ArrayLike) -> np.ndarray:
    """The rate each source applies: the controller's where it set one, the AIMD rate where it gave NaN."""
    fallback = np.asarray(aimd_rate_bps, dtype=float)
    if controller_rate_bps is None:
        return fallback.copy()
    rates = _controller_rates(controller_rate_bps, fallback.size)
    return np.where(np.isnan(rates), fallback, rates)


def next_source_rates(
    rate_bps: ArrayLike,
    flow: FlowStepResult,
    sources: ArrayLike,
    params: AimdParams,
    controller_rate_bps: ArrayLike | None = None,
) -> np.ndarray:
    """Source rates for the next period, given the rates applied in this one and what the data plane did.

    AIMD reacts to this period's loss signal (``flow.dropped_bits`` and the source queue in
    ``flow.queues_bits``). Where ``controller_rate_bps`` holds a number, that number wins.
    """
    rates = np.asarray(rate_bps, dtype=float)
    src = node_indices(sources, flow.queues_bits.shape[1], "sources")
    if src.size != rates.size:
        raise field_error("sources.shape", src.shape, f"({rates.size},), one per session", SwarmEnvError)
    source_queue = flow.queues_bits[np.arange(src.size), src]
    thresholds = params.arrays(rates.size)["queue_threshold_bits"]
    loss = loss_signal(flow.dropped_bits, source_queue, thresholds)
    return resolve_source_rates(controller_rate_bps, aimd_update(rates, loss, params))


def _controller_rates(controller_rate_bps: ArrayLike, num_sessions: int) -> np.ndarray:
    rates = np.asarray(controller_rate_bps, dtype=float)
    if rates.shape != (num_sessions,):
        raise field_error("source_rate_bps.shape", rates.shape, f"({num_sessions},)", ActionError)
    bad = np.flatnonzero(~np.isnan(rates) & ~(np.isfinite(rates) & (rates >= 0)))
    if bad.size:
        s = int(bad[0])
        allowed = "a finite number >= 0, or NaN for 'not set'"
        raise field_error(f"source_rate_bps[{s}]", float(rates[s]), allowed, ActionError)
    return rates
