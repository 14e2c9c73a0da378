"""A certified bracket [U_lb, U_ub] on the max-log-rate optimum with fixed routes and positions.

Why it exists: past ~150 links the SCALE reference runs on an augmented-Lagrangian path whose end point
is only feasible (a lower bound on U*), so a gap measured against it is only a lower bound on the true
gap. For max Σ log r_s this problem has an exact convex form, so an *upper* bound on U* can be certified:

    x_s = ln(r_s/W),  u_l = ln z_l (z = SINR/Γ),  y = ln(p/p_ref);  maximise Σ_s x_s  subject to
    g1_l = ln Σ_s R_ls·e^{x_s} − ln log2(1 + e^{u_l}) ≤ 0      (rate ≤ capacity; ln softplus is concave)
    g2_l = ln Σ_s R_ls·e^{x_s} − ln(R_b/W)              ≤ 0      (the raw bit rate)
    g3_l = u_l − ln G̃_l − y_tx + ln(1 + Σ_m F̃_lm·e^{y_m}) ≤ 0   (u below the achieved log-SINR; log-sum-exp)

on the box of x and y, u in [u_lo, u_hi] with bounds every feasible point satisfies (u_hi: the SNR at
full power; u_lo: the capacity the rate floors need). Every g is convex, so the problem is convex and
equivalent to P1 (capacity grows with u, so g3 is tight at an optimum). Weak duality: for any μ ≥ 0,
U* ≤ D(μ) = max_box Σ x − μ·g(v), a concave maximisation; with v̂ its numerical maximiser,
D(μ) ≤ L(v̂) + max_box ∇L(v̂)·(v − v̂) (concavity), which is the bound reported — rigorous whatever the
accuracy of v̂. μ comes from an augmented-Lagrangian (L-BFGS-B) solve of the same problem, whose end
point, scaled to exact capacities on the full interference model, gives U_lb. Interference pairs below
``drop_below``·N at full power are left out of the bound's model only: fewer interferers can only raise
the SINR, so U_ub stays an upper bound.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import minimize

from decomposition.reference.common import feasible_rates
from decomposition.reference.log_rate import normalise
from decomposition.state import LinkSet
from swarm_env.radio.capacity import fit_gap, shannon_capacity_bps
from swarm_env.scenario import Scenario

LN_LN2 = math.log(math.log(2.0))


@dataclass(frozen=True)
class Bracket:
    """U_lb ≤ U* ≤ U_ub (Σ log r in bit/s), the feasible point behind U_lb, and the work done."""

    lower: float
    upper: float
    rate_bps: np.ndarray  # (S,) the feasible rates of U_lb (0 for inactive sessions)
    power_w: np.ndarray  # (N,)
    rounds: int
    wall_s: float

    @property
    def relative_width(self) -> float:
        """exp((U_ub − U_lb)/S) − 1 over the active sessions: the bracket as a rate gap."""
        active = int(np.sum(self.rate_bps > 0))
        return math.exp((self.upper - self.lower) / max(active, 1)) - 1.0


def _softplus(u: np.ndarray) -> np.ndarray:
    return np.logaddexp(0.0, u)


def _sigmoid(u: np.ndarray) -> np.ndarray:
    return np.exp(-np.logaddexp(0.0, -u))


class _Model:
    """The convex program's functions and gradients in v = (x, u, y)."""

    def __init__(self, links: LinkSet, scenario: Scenario, p_lo_w, p_hi_w, r_lo_bps, r_hi_bps, drop_below: float):
        self.norm = norm = normalise(links, scenario, p_lo_w, p_hi_w, drop_below=drop_below)
        self.active = np.flatnonzero(links.routing.sum(axis=0) > 0)
        self.routing = sp.csr_matrix(links.routing[:, self.active])
        self.n_s, self.n_l, self.n_t = len(self.active), links.num_links, len(norm.t_nodes)
        self.f = sp.csr_matrix((np.exp(norm.log_f), (norm.pair_l, norm.pair_m)), shape=(self.n_l, self.n_t))
        self.sel = sp.csr_matrix((np.ones(self.n_l), (np.arange(self.n_l), norm.tx_col)), shape=(self.n_l, self.n_t))
        x_lo = np.log(r_lo_bps[self.active] / norm.width)
        x_hi = np.log(r_hi_bps[self.active] / norm.width)
        u_hi = norm.log_g + self.sel @ norm.y_hi
        need = self.routing @ np.exp(x_lo)  # the floors' load, in units of W
        u_lo = np.log(np.expm1(need * math.log(2.0)))
        self.lo = np.concatenate([x_lo, np.minimum(u_lo, u_hi), norm.y_lo])
        self.hi = np.concatenate([x_hi, u_hi, norm.y_hi])
        self.ln_cap = math.log(norm.cap)

    def split(self, v):
        return v[:self.n_s], v[self.n_s:self.n_s + self.n_l], v[self.n_s + self.n_l:]

    def constraints(self, v):
        """g (3L,) and the pieces the gradients reuse."""
        x, u, y = self.split(v)
        ex = np.exp(x)
        load = self.routing @ ex
        ln_load = np.log(load)
        sp_u = _softplus(u)
        interf = 1.0 + self.f @ np.exp(y)
        g1 = ln_load - (np.log(sp_u) - LN_LN2)
        g2 = ln_load - self.ln_cap
        g3 = u - self.norm.log_g - self.sel @ y + np.log(interf)
        return np.concatenate([g1, g2, g3]), (ex, load, sp_u, interf)

    def lagrangian_grad(self, v, weights, pieces):
        """∇_v Σ_k w_k·g_k(v) for weights w ≥ 0 (3L,); ``pieces``: what `constraints(v)` returned with g."""
        _, u, y = self.split(v)
        ex, load, sp_u, interf = pieces
        w1, w2, w3 = weights[:self.n_l], weights[self.n_l:2 * self.n_l], weights[2 * self.n_l:]
        gx = ex * (self.routing.T @ ((w1 + w2) / load))
        gu = -w1 * _sigmoid(u) / sp_u + w3
        ey = np.exp(y)
        gy = -(self.sel.T @ w3) + ey * (self.f.T @ (w3 / interf))
        return np.concatenate([gx, gu, gy])


def _dual_bound(model: _Model, mu: np.ndarray, start: np.ndarray) -> float:
    """max_box Σx − μ·g, bounded above through concavity (module docstring)."""

    def neg(v):
        g, pieces = model.constraints(v)
        value = float(np.sum(model.split(v)[0]) - mu @ g)
        grad = -model.lagrangian_grad(v, mu, pieces)
        grad[:model.n_s] += 1.0
        return -value, -grad

    res = minimize(neg, np.clip(start, model.lo, model.hi), jac=True, method="L-BFGS-B",
                   bounds=list(zip(model.lo, model.hi, strict=True)),
                   options={"maxiter": 5000, "ftol": 1e-15, "gtol": 1e-11})
    value, grad = -res.fun, -res.jac
    best = np.where(grad > 0, model.hi, model.lo)  # the linear majorant's maximiser over the box
    return float(value + grad @ (best - res.x))


def bracket_log_rate(links: LinkSet, scenario: Scenario, p_lo_w: np.ndarray, p_hi_w: np.ndarray,
                     r_lo_bps: np.ndarray, r_hi_bps: np.ndarray, *, rounds: int = 40, tol: float = 1e-4,
                     drop_below: float = 1e-6) -> Bracket:
    """U_lb ≤ U* ≤ U_ub for max Σ log r with the routes and positions of ``links`` (module docstring).

    Augmented-Lagrangian rounds until (U_ub − U_lb)/S ≤ ``tol`` or ``rounds`` are done."""
    t0 = time.perf_counter()
    model = _Model(links, scenario, p_lo_w, p_hi_w, r_lo_bps, r_hi_bps, drop_below)
    gap = fit_gap(scenario.channel).gap_linear
    width = model.norm.width
    # start: full power, u at the achieved SINR, rates at the floors
    y0 = model.norm.y_hi.copy()
    u0 = np.clip(model.norm.log_g + model.sel @ y0 - np.log(1.0 + model.f @ np.exp(y0)), model.lo[model.n_s:model.n_s +
                 model.n_l], model.hi[model.n_s:model.n_s + model.n_l])
    v = np.concatenate([model.lo[:model.n_s], u0, y0])
    mu = np.zeros(3 * model.n_l)
    rho = 1.0
    lower, upper = -math.inf, math.inf
    best_rates = np.zeros(len(r_lo_bps))
    best_power = np.zeros(links.cross_gain.shape[1])
    bounds = list(zip(model.lo, model.hi, strict=True))
    done = 0
    while done < rounds:
        done += 1
        def al(v, mu=mu, rho=rho):
            g, pieces = model.constraints(v)
            mult = np.maximum(0.0, mu + rho * g)
            f = -float(np.sum(model.split(v)[0])) + float(mult @ mult - mu @ mu) / (2.0 * rho)
            grad = model.lagrangian_grad(v, mult, pieces)
            grad[:model.n_s] -= 1.0
            return f, grad

        v = minimize(al, v, jac=True, method="L-BFGS-B", bounds=bounds,
                     options={"maxiter": 3000, "ftol": 1e-15, "gtol": 1e-10}).x
        g, _ = model.constraints(v)
        mu = np.maximum(0.0, mu + rho * g)
        rho = min(rho * 3.0, 1e6)
        # U_lb: this point's powers and rates on the exact model, scaled to feasible
        power = np.array(p_lo_w, dtype=float)
        power[model.norm.t_nodes] = np.exp(model.split(v)[2]) * model.norm.p_ref
        rates = np.zeros(len(r_lo_bps))
        rates[model.active] = np.exp(model.split(v)[0]) * width
        cap = shannon_capacity_bps(links.sinr(power), gap, scenario.channel)
        feasible, _ = feasible_rates(links, rates, cap)
        value = float(np.sum(np.log(feasible[model.active])))
        if value > lower:
            lower, best_rates, best_power = value, feasible, power
        upper = min(upper, _dual_bound(model, mu, v) + model.n_s * math.log(width))
        if (upper - lower) / model.n_s <= tol:
            break
    return Bracket(lower, upper, best_rates, best_power, done, time.perf_counter() - t0)
