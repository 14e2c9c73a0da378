"""SCALE for instances past cvxpy's compile limit (~150 links, MATH.md §3.1, §6).

The same SCALE outer loop as `log_rate`, but each convex surrogate

    max Σ_s U(r_s)  s.t.  Σ_s R_ls·r_s ≤ s_l(y) = (α_l·(ln G̃_l + y_tx − ln(1 + Σ_m F̃_lm·e^{y_m})) + β_l)/ln 2,
                          Σ_s R_ls·r_s ≤ R_b/W,  box on y and r

is solved in (x = ln r/W, y) by an augmented Lagrangian (Powell–Hestenes–Rockafellar) for the
inequalities g_l = load_l − s_l ≤ 0: L-BFGS-B minimises −U + (1/2ρ)·Σ_l ([λ_l + ρ·g_l]²₊ − λ_l²) over the
box, then λ ← [λ + ρ·g]₊, with ρ raised ×10 while the violation falls less than 4× per round.
Gradients are in closed form and the interference sparse (pairs below N − 40 dB at full power are
dropped from the surrogate only). The end point may overload links by the AL tolerance (1e-7
relative); the caller scales each session to its exact capacity share on the *full* model
(`common.feasible_rates`), so the reported point is feasible and its value is a lower bound on the
SCALE/KKT value (an achievable point), not a certified optimum.
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.sparse as sp
from scipy.optimize import minimize

from decomposition.reference.log_rate import LN2, RateSolution, initial_log_powers, normalise, scale_weights
from decomposition.state import LinkSet
from swarm_env.scenario import Scenario

AL_ROUNDS = 30
AL_TOL = 1e-8  # in loads normalised by W (loads are ~1e-3…1): the end point's overload, before scaling
AL_RHO_MAX = 1e5


def solve_rates_penalty(links: LinkSet, scenario: Scenario, p_lo_w: np.ndarray, p_hi_w: np.ndarray,
                        r_lo_bps: np.ndarray, r_hi_bps: np.ndarray, objective: str, *, starts: int = 3,
                        seed: int = 0, tol: float = 1e-6, max_iter: int = 100) -> tuple[RateSolution, dict]:
    """Best of ``starts`` SCALE runs with augmented-Lagrangian/L-BFGS-B surrogate solves."""
    t0 = time.perf_counter()
    norm = normalise(links, scenario, p_lo_w, p_hi_w, drop_below=1e-4)
    n_l, n_t = links.num_links, len(norm.t_nodes)
    f_mat = sp.csr_matrix((np.exp(norm.log_f), (norm.pair_l, norm.pair_m)), shape=(n_l, n_t))
    f_t = f_mat.T.tocsr()
    sel_tx = sp.csr_matrix((np.ones(n_l), (np.arange(n_l), norm.tx_col)), shape=(n_l, n_t))
    routing = sp.csr_matrix(links.routing)
    routing_t = routing.T.tocsr()
    x_lo, x_hi = np.log(r_lo_bps / norm.width), np.log(r_hi_bps / norm.width)
    n_s = len(x_lo)
    log_rate = objective == "max_log_rate"

    def z_exact(y: np.ndarray) -> np.ndarray:
        return np.exp(norm.log_g + sel_tx @ y) / (1.0 + f_mat @ np.exp(y))

    def constraint_terms(v: np.ndarray, alpha: np.ndarray, beta: np.ndarray):
        """g = (load − s, load − cap) and what the gradients need."""
        x, y = v[:n_s], v[n_s:]
        ex, ey = np.exp(x), np.exp(y)
        interf = 1.0 + f_mat @ ey
        s = (alpha * (norm.log_g + sel_tx @ y - np.log(interf)) + beta) / LN2
        load = routing @ ex
        return np.concatenate([load - s, load - norm.cap]), ex, ey, interf

    def al_fg(v: np.ndarray, alpha: np.ndarray, beta: np.ndarray, lam: np.ndarray, rho: float):
        g, ex, ey, interf = constraint_terms(v, alpha, beta)
        mult = np.maximum(0.0, lam + rho * g)
        obj = -np.sum(v[:n_s]) if log_rate else -np.sum(ex)
        f = obj + float(mult @ mult - lam @ lam) / (2.0 * rho)
        m1, m2 = mult[:n_l], mult[n_l:]
        gx = (-np.ones(n_s) if log_rate else -ex) + ex * (routing_t @ (m1 + m2))
        w = alpha * m1 / LN2
        gy = -(sel_tx.T @ w - ey * (f_t @ (w / interf)))
        return f, np.concatenate([gx, gy])

    def surrogate_solve(v: np.ndarray, alpha: np.ndarray, beta: np.ndarray, lam: np.ndarray):
        rho, viol_prev = 10.0, math.inf
        for _ in range(AL_ROUNDS):
            res = minimize(al_fg, v, args=(alpha, beta, lam, rho), jac=True, method="L-BFGS-B", bounds=bounds,
                           options={"maxiter": 2000, "ftol": 1e-14, "gtol": 1e-9})
            v = res.x
            g, *_ = constraint_terms(v, alpha, beta)
            lam = np.maximum(0.0, lam + rho * g)
            viol = float(np.max(np.maximum(g, -lam / rho), initial=0.0))  # primal + complementarity residual
            if viol <= AL_TOL:
                break
            if viol > 0.25 * viol_prev:
                rho = min(10.0 * rho, AL_RHO_MAX)
            viol_prev = viol
        return v, lam

    bounds = list(zip(np.concatenate([x_lo, norm.y_lo]), np.concatenate([x_hi, norm.y_hi]), strict=True))
    best: RateSolution | None = None
    runs = []
    for y0 in initial_log_powers(norm, starts, seed):
        v = np.concatenate([x_lo, np.clip(y0, norm.y_lo, norm.y_hi)])
        history: list[float] = []
        status = "max_iter"
        lam = np.zeros(2 * n_l)
        for _ in range(max_iter):
            alpha, beta = scale_weights(z_exact(v[n_s:]))
            v, lam = surrogate_solve(v, alpha, beta, lam)
            r = np.exp(v[:n_s]) * norm.width
            history.append(float(np.sum(np.log(r))) if log_rate else float(np.sum(r)))
            scale = 1.0 if log_rate else max(1.0, abs(history[-1]))
            if len(history) > 1 and abs(history[-1] - history[-2]) <= tol * scale:
                status = "converged"
                break
        power = np.zeros(links.cross_gain.shape[1])
        power[norm.t_nodes] = np.exp(v[n_s:]) * norm.p_ref
        sol = RateSolution(power, np.exp(v[:n_s]) * norm.width, history[-1] if history else -math.inf,
                           len(history), status, tuple(history))
        runs.append((sol.value, sol.iterations, sol.status))
        if best is None or sol.value > best.value:
            best = sol
    assert best is not None
    return best, {"runs": runs, "pairs": len(norm.pair_l), "solve_s": time.perf_counter() - t0}
