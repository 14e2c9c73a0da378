"""P1 with fixed routes and positions: max Σ_s U(r_s) s.t. R·r ≤ c(p), by SCALE (MATH.md §2, §3.1).

    c_l(p) = min(W·log2(1 + z_l), R_b),   z_l = SINR_l/Γ = G̃_l·q_tx(l) / (1 + Σ_m F̃_lm·q_m)

with powers and gains normalised by the noise (q = p/p_ref, G̃ = g·p_ref/(Γ·N), F̃ = F·p_ref/N).
SCALE (Papandriopoulos–Evans 2009): ln(1 + z) ≥ α·ln z + β with α = z0/(1+z0), β = ln(1+z0) − α·ln z0,
tight at z0. In y = ln q, ln z_l = ln G̃_l + y_tx − ln(1 + Σ_m F̃_lm·e^{y_m}) is concave (log-sum-exp),
so each surrogate is a convex exponential-cone program. The interference term is vectorised through
t_l ≥ ln(1 + Σ_m F̃_lm·e^{y_m}) ⇔ e^{−t_l} + Σ_m e^{ln F̃_lm + y_m − t_l} ≤ 1, and α, β are
cp.Parameters, so the problem is compiled once (DPP) and re-solved with new (α, β) each iteration.
Each iterate is feasible for the next surrogate, so the objective rises monotonically to a KKT point
of the exact problem; a KKT point, not a certified global optimum, hence several starts.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from decomposition.state import LinkSet
from swarm_env.radio.capacity import fit_gap
from swarm_env.scenario import Scenario

LN2 = math.log(2.0)
# tighter than Clarabel's 1e-8 defaults (rates are ~1e-3 in units of W, so those leave ~1e-6
# relative slack in U); 1e-10 and below make Clarabel report "inaccurate" on 30+ link instances
CLARABEL_OPTIONS = {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9}
# deep in the low-SINR regime (z ≈ 0.01, α ≈ 0.01) Clarabel can stop with InsufficientProgress; a
# shorter maximum step fraction gets through (seen on a 100-node, 78-link swarm from full power)
CLARABEL_RETRIES = (CLARABEL_OPTIONS, {**CLARABEL_OPTIONS, "max_step_fraction": 0.9}, {"max_step_fraction": 0.8})


@dataclass(frozen=True)
class RateSolution:
    power_w: np.ndarray  # (N,)
    rate_bps: np.ndarray  # (S,) the solver's rates (feasible on the surrogate, hence on the exact model)
    value: float  # surrogate objective at convergence, in the objective's units (log bit/s or bit/s)
    iterations: int
    status: str
    history: tuple[float, ...]


@dataclass
class _Normalised:
    """The link model in solver units: q = p/p_ref, rates as r/W, gains over Γ·N and N."""

    t_nodes: np.ndarray  # (T,) node index per power variable
    tx_col: np.ndarray  # (L,) power-variable column of each link's transmitter
    log_g: np.ndarray  # (L,) ln G̃
    pair_l: np.ndarray  # (P,) link of each interference pair
    pair_m: np.ndarray  # (P,) power column of each pair
    log_f: np.ndarray  # (P,) ln F̃
    p_ref: float
    y_lo: np.ndarray
    y_hi: np.ndarray
    width: float  # W
    cap: float  # R_b / W

    def z(self, y: np.ndarray) -> np.ndarray:
        """Exact z_l = SINR_l/Γ at y (same numbers as LinkSet.sinr/Γ, in the normalised units)."""
        interf = np.zeros(len(self.log_g))
        np.add.at(interf, self.pair_l, np.exp(self.log_f + y[self.pair_m]))
        return np.exp(self.log_g + y[self.tx_col]) / (1.0 + interf)


def normalise(links: LinkSet, scenario: Scenario, p_lo_w: np.ndarray, p_hi_w: np.ndarray,
              drop_below: float = 1e-9) -> _Normalised:
    """Interference pairs whose term at p_max is below ``drop_below``·N are dropped (a ≤1e-9 relative change)."""
    t_nodes = links.transmitters
    col = np.full(len(p_lo_w), -1)
    col[t_nodes] = np.arange(len(t_nodes))
    p_ref = float(np.max(p_hi_w[t_nodes]))
    gap = fit_gap(scenario.channel).gap_linear
    f = links.cross_gain[:, t_nodes] * p_ref / links.noise_w
    keep = f * (p_hi_w[t_nodes] / p_ref)[None, :] > drop_below
    pair_l, pair_m = np.nonzero(keep)
    return _Normalised(
        t_nodes=t_nodes, tx_col=col[links.tx], log_g=np.log(links.direct_gain * p_ref / (gap * links.noise_w)),
        pair_l=pair_l, pair_m=pair_m, log_f=np.log(f[pair_l, pair_m]), p_ref=p_ref,
        y_lo=np.log(p_lo_w[t_nodes] / p_ref), y_hi=np.log(p_hi_w[t_nodes] / p_ref),
        width=scenario.channel.capacity_bandwidth_hz,
        cap=scenario.channel.raw_bit_rate_bps / scenario.channel.capacity_bandwidth_hz,
    )


def scale_weights(z0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """α = z0/(1+z0), β = ln(1+z0) − α·ln z0: the SCALE lower bound α·ln z + β ≤ ln(1+z), tight at z0."""
    alpha = z0 / (1.0 + z0)
    return alpha, np.log1p(z0) - alpha * np.log(z0)


class ScaleProblem:
    """The SCALE surrogate compiled once; `solve` runs the SCALE loop from one start.

    Parameters: α, the offset α∘ln G̃ + β (one parameter, so that α·ln G̃ is not a DPP product of two
    parameters) and ln F̃. New gains with the same interference pattern (the motion layer) only
    need `set_gains`, no recompilation.
    """

    def __init__(self, links: LinkSet, norm: _Normalised, r_lo_bps: np.ndarray, r_hi_bps: np.ndarray,
                 objective: str) -> None:
        self.links, self.norm, self.objective = links, norm, objective
        n_l, n_t, n_s = links.num_links, len(norm.t_nodes), links.routing.shape[1]
        self.y = cp.Variable(n_t)
        self.t = cp.Variable(n_l)
        self.r = cp.Variable(n_s)
        self.alpha = cp.Parameter(n_l, nonneg=True)
        self.offset = cp.Parameter(n_l)
        n_p = len(norm.pair_l)
        self.log_f = cp.Parameter(n_p)
        self.log_f.value = norm.log_f
        sel_tx = sp.csr_matrix((np.ones(n_l), (np.arange(n_l), norm.tx_col)), shape=(n_l, n_t))
        cons = [self.y >= norm.y_lo, self.y <= norm.y_hi,
                self.r >= r_lo_bps / norm.width, self.r <= r_hi_bps / norm.width]
        if n_p:
            sel_m = sp.csr_matrix((np.ones(n_p), (np.arange(n_p), norm.pair_m)), shape=(n_p, n_t))
            sel_l = sp.csr_matrix((np.ones(n_p), (np.arange(n_p), norm.pair_l)), shape=(n_p, n_l))
            cons.append(sel_l.T @ cp.exp(self.log_f + sel_m @ self.y - sel_l @ self.t) + cp.exp(-self.t) <= 1)
        else:
            cons.append(self.t >= 0)
        routing = sp.csr_matrix(links.routing)
        log_z_var = sel_tx @ self.y - self.t  # ln z − ln G̃
        cons.append(routing @ self.r <= (cp.multiply(self.alpha, log_z_var) + self.offset) / LN2)
        cons.append(routing @ self.r <= norm.cap)
        goal = cp.sum(cp.log(self.r)) if objective == "max_log_rate" else cp.sum(self.r)
        self.problem = cp.Problem(cp.Maximize(goal), cons)

    def structure(self) -> tuple[bytes, ...]:
        return structure_key(self.links, self.norm)

    def set_gains(self, links: LinkSet, norm: _Normalised) -> None:
        """New gains for the same links and interference pattern (checked)."""
        if structure_key(links, norm) != self.structure():
            raise ValueError("set_gains needs the same links and interference pairs")
        self.links, self.norm = links, norm
        self.log_f.value = norm.log_f

    def _value_bps(self, r_hat: np.ndarray) -> float:
        """The objective in bit/s units: Σ ln r_s, or Σ r_s."""
        r = r_hat * self.norm.width
        return float(np.sum(np.log(r))) if self.objective == "max_log_rate" else float(np.sum(r))

    def _solve_surrogate(self) -> str:
        """Clarabel with tight tolerances; on a failure or an inaccurate answer, the retry settings."""
        for options in CLARABEL_RETRIES:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)  # "solution may be inaccurate": handled here
                    self.problem.solve(solver=cp.CLARABEL, **options)
            except cp.error.SolverError:
                continue
            if self.problem.status == cp.OPTIMAL:
                return cp.OPTIMAL
        return self.problem.status if self.problem.status is not None else "solver_error"

    def solve(self, y0: np.ndarray, tol: float = 1e-6, max_iter: int = 200) -> RateSolution:
        y = np.clip(y0, self.norm.y_lo, self.norm.y_hi)
        history: list[float] = []
        status = "max_iter"
        inaccurate = 0
        r_hat = np.zeros(self.links.routing.shape[1])
        for _ in range(max_iter):
            alpha, beta = scale_weights(self.norm.z(y))
            self.alpha.value, self.offset.value = alpha, alpha * self.norm.log_g + beta
            status_now = self._solve_surrogate()
            inaccurate += status_now == cp.OPTIMAL_INACCURATE
            if status_now not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                status = status_now if not history else f"stopped ({status_now}) after {len(history)} iterations"
                break
            y = np.clip(self.y.value, self.norm.y_lo, self.norm.y_hi)
            r_hat = np.maximum(self.r.value, 1e-300)
            history.append(self._value_bps(r_hat))
            # |ΔU| ≤ tol: absolute for Σ log r (already scale-free), relative for Σ r in bit/s
            scale = 1.0 if self.objective == "max_log_rate" else max(1.0, abs(history[-1]))
            if len(history) > 1 and abs(history[-1] - history[-2]) <= tol * scale:
                status = "converged"
                break
        if inaccurate:
            status += f" ({inaccurate} inaccurate surrogate solves)"
        power = np.zeros(self.links.cross_gain.shape[1])
        power[self.norm.t_nodes] = np.exp(y) * self.norm.p_ref
        return RateSolution(power, r_hat * self.norm.width, history[-1] if history else -math.inf,
                            len(history), status, tuple(history))


def structure_key(links: LinkSet, norm: _Normalised) -> tuple[bytes, ...]:
    """What a compiled `ScaleProblem` depends on besides the gains."""
    return (links.tx.tobytes(), links.rx.tobytes(), links.routing.tobytes(), norm.pair_l.tobytes(),
            norm.pair_m.tobytes(), norm.y_lo.tobytes(), norm.y_hi.tobytes())


def initial_log_powers(norm: _Normalised, starts: int, seed: int) -> list[np.ndarray]:
    """Start 0: full power; start 1: mid-range in dB; the rest uniform in the dB box (seeded)."""
    rng = np.random.default_rng(seed)
    out = [norm.y_hi.copy()]
    if starts > 1:
        out.append(0.5 * (norm.y_lo + norm.y_hi))
    while len(out) < starts:
        out.append(rng.uniform(norm.y_lo, norm.y_hi))
    return out[:max(starts, 1)]


def solve_rates_scale(links: LinkSet, scenario: Scenario, p_lo_w: np.ndarray, p_hi_w: np.ndarray,
                      r_lo_bps: np.ndarray, r_hi_bps: np.ndarray, objective: str, *, starts: int = 3,
                      seed: int = 0, tol: float = 1e-6) -> tuple[RateSolution, dict]:
    """Best of ``starts`` SCALE runs (one compiled problem); returns it and timing details."""
    t0 = time.perf_counter()
    norm = normalise(links, scenario, p_lo_w, p_hi_w)
    prob = ScaleProblem(links, norm, r_lo_bps, r_hi_bps, objective)
    best: RateSolution | None = None
    runs = []
    for y0 in initial_log_powers(norm, starts, seed):
        sol = prob.solve(y0, tol=tol)
        runs.append((sol.value, sol.iterations, sol.status))
        if best is None or sol.value > best.value:
            best = sol
    assert best is not None
    return best, {"runs": runs, "pairs": len(norm.pair_l), "solve_s": time.perf_counter() - t0}
