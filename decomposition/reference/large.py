"""SCALE for instances past cvxpy's compile limit (~150 links, MATH.md §3.1, §6).

The same SCALE outer loop as `log_rate`, but each convex surrogate

    max Σ_s U(r_s)  s.t.  Σ_s R_ls·r_s ≤ s_l(y) = (α_l·(ln G̃_l + y_tx − ln(1 + Σ_m F̃_lm·e^{y_m})) + β_l)/ln 2,
                          Σ_s R_ls·r_s ≤ R_b/W,  box on y and r

is solved in (x = ln r/W, y) by L-BFGS-B on the quadratic penalty −U + (ρ/2)·Σ_l [viol_l]²₊ with
ρ = 10², 10⁴, …, 10⁸ (warm-started), gradients in closed form and sparse interference (pairs below
N − 40 dB at full power are dropped from the surrogate only). The penalty optimum may overload links
by O(1/ρ); the caller scales each session to its exact capacity share on the *full* model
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


def solve_rates_penalty(links: LinkSet, scenario: Scenario, p_lo_w: np.ndarray, p_hi_w: np.ndarray,
                        r_lo_bps: np.ndarray, r_hi_bps: np.ndarray, objective: str, *, starts: int = 3,
                        seed: int = 0, tol: float = 1e-6, max_iter: int = 100) -> tuple[RateSolution, dict]:
    """Best of ``starts`` SCALE runs with penalty/L-BFGS-B surrogate solves."""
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

    def penalty_fg(v: np.ndarray, alpha: np.ndarray, beta: np.ndarray, rho: float) -> tuple[float, np.ndarray]:
        x, y = v[:n_s], v[n_s:]
        ex, ey = np.exp(x), np.exp(y)
        interf = 1.0 + f_mat @ ey
        s = (alpha * (norm.log_g + sel_tx @ y - np.log(interf)) + beta) / LN2
        load = routing @ ex
        v1 = np.maximum(0.0, load - s)
        v2 = np.maximum(0.0, load - norm.cap)
        obj = -np.sum(x) if log_rate else -np.sum(ex)
        f = obj + 0.5 * rho * float(v1 @ v1 + v2 @ v2)
        gx = (-np.ones(n_s) if log_rate else -ex) + rho * ex * (routing_t @ (v1 + v2))
        w = alpha * v1 / LN2
        gy = -rho * (sel_tx.T @ w - ey * (f_t @ (w / interf)))
        return f, np.concatenate([gx, gy])

    bounds = list(zip(np.concatenate([x_lo, norm.y_lo]), np.concatenate([x_hi, norm.y_hi]), strict=True))
    best: RateSolution | None = None
    runs = []
    for y0 in initial_log_powers(norm, starts, seed):
        v = np.concatenate([x_lo, np.clip(y0, norm.y_lo, norm.y_hi)])
        history: list[float] = []
        status = "max_iter"
        for _ in range(max_iter):
            alpha, beta = scale_weights(z_exact(v[n_s:]))
            for rho in (1e2, 1e4, 1e6, 1e8):
                res = minimize(penalty_fg, v, args=(alpha, beta, rho), jac=True, method="L-BFGS-B", bounds=bounds,
                               options={"maxiter": 5000, "ftol": 1e-15, "gtol": 1e-10})
                v = res.x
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
