"""The SCALE-tracking primal-dual updates of max Σ log r_s, shared by the node program and the batch engine.

Why these updates (MATH.md §3.1, §6): with exact capacities the Lagrangian of P1 is not concave in the
log-powers y at low SINR, so a primal-dual iteration on it has no stable saddle (on 100-node swarms it
diverged). SCALE's surrogate ĉ_l = (W/ln 2)·(α_l·ln z_l + β_l), tight at an anchor z0_l, *is* concave
in y; the centralized reference re-anchors after solving each surrogate. A node cannot wait for an
inner solve, so each receiver moves its anchor slowly toward the measured z (in log, step ε per
iteration): the price/power loop then runs on an almost fixed concave problem and tracks its KKT point
while the anchor converges — a two-timescale SCALE. Every function works on scalars (one node) and on
arrays (all links or nodes at once), so `LogRateSolver` and `decomposition.batch` run the same numbers.

* anchor:      ln z0 ← ln z0 + ε·(ln z − ln z0)
* surrogate:   ĉ = clip((W/ln 2)·(α·ln z + β), 1 bit/s, R_b),  α = z0/(1 + z0), β = ln(1 + z0) − α·ln z0
* price:       λ ← clip(λ·exp(a·d) + a·d⁺·κ/(H·ĉ), floor, ceiling), d = clip(load/ĉ − 1, −1, 1)
               (the additive part lets a floored price catch up); the ceiling 1/r_min is the
               price at which every session on the link already sits at its rate floor, so a link that
               cannot carry r_min (transiently, at the start) stops winding its price up (anti-windup)
* ψ = λ·(W/ln 2)·α (∂ĉ/∂y_tx weighted by the price; 0 where ĉ is capped), m = ψ/I
* rate:        ln r ← ln r + β_s·(ln clip(w/q, r_min, r_max) − ln r),  β_s = min(1, b/H_s): a source on
               an H-hop path, whose price sums H links that all react to it, damps its response by 1/H
               (the delay-stability scaling of Paganini et al.: loop gain ∝ number of bottlenecks)
* power:       y ← clip(y + η·(A − p·B)/(A + p·B)), A = Σ own ψ, B = Σ m·ζ·G over the links it
               interferes with: a gradient step on the surrogate Lagrangian, normalised to [−η, η]
               (scale-free: prices span many decades); A and B arrive one iteration late in the
               messages and are extrapolated one step (A·(A/A_prev)), the optimistic correction that
               keeps the delayed saddle iteration from oscillating.
"""

from __future__ import annotations

import math

import numpy as np

LN2 = math.log(2.0)
TINY = 1e-300

# defaults, tuned on the 100-node grid swarm and checked on s3 and the 1000-node swarm
PRICE_GAIN = 0.4  # a
ANCHOR_SMOOTHING = 0.05  # ε
POWER_GAIN = 0.15  # η (nepers of power per iteration at most)
RATE_HOPS_GAIN = 3.0  # b
PRICE_CEILING = 1.0  # × 1/r_min
PRICE_CATCH_UP = 0.03  # κ: additive step of an overloaded link, × 1/(H·ĉ) per unit overload
EXTRAPOLATION = 1.0  # exponent of the one-step extrapolation of the delayed power terms


def anchor_update(log_z0, log_z, smoothing: float):
    """The receiver's SCALE anchor moves a fraction ``smoothing`` toward the measured ln z."""
    return log_z0 + smoothing * (log_z - log_z0)


def scale_weights(log_z0):
    """(α, β) of the SCALE bound ln(1 + z) ≥ α·ln z + β tight at z0."""
    z0 = np.exp(log_z0)
    alpha = z0 / (1.0 + z0)
    beta = np.log1p(z0) - alpha * log_z0
    return alpha, beta


def surrogate_capacity(log_z, alpha, beta, bandwidth_hz: float, raw_bit_rate_bps: float):
    """ĉ = clip((W/ln 2)·(α·ln z + β), 1, R_b) in bit/s."""
    return np.clip(bandwidth_hz / LN2 * (alpha * log_z + beta), 1.0, raw_bit_rate_bps)


def surrogate_slope(alpha, capacity, bandwidth_hz: float, raw_bit_rate_bps: float):
    """∂ĉ/∂ln SINR = (W/ln 2)·α, 0 where ĉ sits at R_b."""
    return np.where(capacity < raw_bit_rate_bps, bandwidth_hz / LN2 * alpha, 0.0)


def price_update(lam, load, capacity, gain: float, floor, ceiling, scale=0.0):
    """Scale-free congestion price step, clipped to [floor, ceiling]; an overloaded link also adds
    gain·overload·``scale`` (``scale`` = κ/(H·ĉ), κ times the price of a sole bottleneck), so a price
    that sat at its floor while the link had slack catches up in ~1/(κ·gain·overload) steps instead of
    ln(1/floor)/(gain·overload) (on the toy a link turned bottleneck late: 1.9 % overload, ~900 steps).
    κ = 1 diverges on the 100-node swarm (its paths have 12–17 hops, not H = 3), κ = 0.1 oscillates."""
    step = np.clip(np.asarray(load) / np.asarray(capacity) - 1.0, -1.0, 1.0)
    grown = lam * np.exp(gain * step) + gain * np.maximum(step, 0.0) * scale
    return np.minimum(np.maximum(grown, floor), ceiling)


def hop_damping(hops, gain: float):
    """β_s = min(1, b/H_s)."""
    return np.minimum(1.0, gain / np.maximum(hops, 1))


def rate_update(rate, price, weight, lo, hi, damping):
    """Log-rate step toward the maximizer w/q of w·ln r − r·q, within [lo, hi]."""
    now = np.log(np.clip(rate, lo, hi))
    target = np.log(np.clip(weight / np.maximum(price, TINY), lo, hi))
    return np.exp(now + damping * (target - now))


def extrapolate(current, previous, exponent: float):
    """One-step log-linear extrapolation current·(current/previous)^e; ``current`` where there is no history."""
    current = np.asarray(current, dtype=float)
    previous = np.asarray(previous, dtype=float)
    ok = (current > 0.0) & (previous > 0.0)
    ratio = np.where(ok, current / np.where(ok, previous, 1.0), 1.0)
    return np.where(ok, current * ratio ** exponent, current)


def power_step(log_power, own_weight, interference_price, gain: float, log_lo, log_hi):
    """y + η·(A − p·B)/(A + p·B), projected on the power box; y unchanged where A = B = 0."""
    p = np.exp(log_power)
    cost = p * interference_price
    total = own_weight + cost
    direction = np.where(total > 0.0, (own_weight - cost) / np.where(total > 0.0, total, 1.0), 0.0)
    return np.clip(log_power + gain * direction, log_lo, log_hi)
