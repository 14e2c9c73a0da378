"""P2, min-power with SINR floors, for fixed routes and positions: a linear program (MATH.md §2, §3.4).

    min Σ_{i∈T} p_i  s.t.  g_l·p_tx(l) − γ_l·(Σ_j F_lj·p_j) ≥ γ_l·N  (every active link l),
                           p_min,i ≤ p_i ≤ p_max,i

SINR_l ≥ γ_l is exactly that linear inequality, so the LP is the problem, not an approximation.
Without the box, and with one link per transmitter, the floors can be met at all iff ρ(DF) < 1
(D = diag(γ_l/g_l), F restricted to the transmitters' columns), and then p* = (I − DF)⁻¹·D·N·1 is
the componentwise least solution; the box either leaves it alone or makes the LP infeasible.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from decomposition.directive import Directive
from decomposition.reference.common import InfeasibleDirective
from decomposition.state import LinkSet
from swarm_env.radio.capacity import fit_gap
from swarm_env.scenario import Scenario
from swarm_env.units import db_to_linear


def sinr_targets(directive: Directive, scenario: Scenario, links: LinkSet,
                 names: tuple[str, ...]) -> np.ndarray:
    """γ_l (linear): the transmitter's "min_sinr_db", raised to what its sessions' "min_rate_bps" needs.

    A rate floor r_min needs W·log2(1 + SINR/Γ) ≥ Σ_s R_ls·r_min,s, i.e. SINR ≥ Γ·(2^(load/W) − 1);
    beyond the raw bit rate R_b no SINR suffices.
    """
    ids = scenario.node_ids
    src, _ = scenario.session_endpoints()
    ch = scenario.channel
    gamma = np.zeros(links.num_links)
    for l_idx, t in enumerate(links.tx):
        db = directive.constraint("min_sinr_db", ids[t], None)
        if db is not None:
            gamma[l_idx] = float(db_to_linear(float(db)))
    r_min = np.array([float(directive.constraint("min_rate_bps", ids[s], 0.0) or 0.0) for s in src])
    load = links.routing @ r_min
    over = np.flatnonzero(load > ch.raw_bit_rate_bps)
    if over.size:
        bad = tuple(names[i] for i in over)
        raise InfeasibleDirective(f"min_rate_bps load exceeds the raw bit rate {ch.raw_bit_rate_bps:g} bit/s on "
                                  f"links {', '.join(bad)}", links=bad, constraint="min_rate_bps")
    gap = fit_gap(ch).gap_linear
    gamma = np.maximum(gamma, gap * np.expm1(load / ch.capacity_bandwidth_hz * np.log(2.0)))
    if not np.any(gamma > 0):
        raise InfeasibleDirective("min_power needs a 'min_sinr_db' or 'min_rate_bps' constraint",
                                  constraint="min_sinr_db")
    return gamma


def spectral_radius_df(links: LinkSet, gamma: np.ndarray) -> float | None:
    """ρ(DF) of the link-level coupling, or None when some node transmits on several links."""
    tx = links.tx
    if len(np.unique(tx)) != len(tx):
        return None
    df = (gamma / links.direct_gain)[:, None] * links.cross_gain[:, tx]
    return float(np.max(np.abs(np.linalg.eigvals(df)))) if len(tx) else 0.0


def closed_form_power(links: LinkSet, gamma: np.ndarray) -> np.ndarray:
    """p* = (I − DF)⁻¹·D·N·1 per link (one link per transmitter, ρ(DF) < 1): the unboxed optimum."""
    tx = links.tx
    d = gamma / links.direct_gain
    df = d[:, None] * links.cross_gain[:, tx]
    return np.linalg.solve(np.eye(len(tx)) - df, d * links.noise_w)


def _lp(links: LinkSet, gamma: np.ndarray, lo: np.ndarray, hi: np.ndarray | None):
    """The LP over the transmitters' powers, scaled to p_ref = max p_max and normalised rows (≥ 1)."""
    t_nodes = links.transmitters
    col = {int(n): k for k, n in enumerate(t_nodes)}
    p_ref = float(np.max(hi[t_nodes])) if hi is not None else float(np.max(lo[t_nodes]) * 1e6)
    a = -links.cross_gain[:, t_nodes] * p_ref / links.noise_w
    with np.errstate(divide="ignore"):
        signal = links.direct_gain * p_ref / (gamma * links.noise_w)
    for l_idx, t in enumerate(links.tx):
        a[l_idx, col[int(t)]] += signal[l_idx]
    bounds = [(lo[n] / p_ref, None if hi is None else hi[n] / p_ref) for n in t_nodes]
    rows = gamma > 0  # a link without a floor (γ = 0) constrains nothing
    res = linprog(np.ones(len(t_nodes)), A_ub=-a[rows], b_ub=-np.ones(int(rows.sum())), bounds=bounds,
                  method="highs")
    return res, p_ref


def _diagnose(links: LinkSet, gamma: np.ndarray, lo: np.ndarray, hi: np.ndarray, names: tuple[str, ...],
              node_ids: tuple[str, ...]) -> InfeasibleDirective:
    """Why the box LP is infeasible: a link short even without interference, no power level at all
    (ρ(DF) ≥ 1 / the unboxed LP infeasible), or the least solution above p_max at some nodes."""
    with np.errstate(divide="ignore"):
        gamma_db = 10.0 * np.log10(gamma)
    snr_max = links.direct_gain * hi[links.tx] / links.noise_w
    weak = np.flatnonzero(snr_max < gamma * (1 - 1e-9))
    if weak.size:
        bad = tuple(names[i] for i in weak)
        return InfeasibleDirective(
            f"min_sinr_db infeasible: links {', '.join(bad)} cannot reach γ = "
            f"{', '.join(f'{gamma_db[i]:.2f}' for i in weak)} dB even at p_max without interference "
            f"(SNR at p_max {', '.join(f'{10 * np.log10(snr_max[i]):.2f}' for i in weak)} dB)",
            links=bad, constraint="min_sinr_db", value=float(gamma_db[weak].max()))
    rho = spectral_radius_df(links, gamma)
    res, p_ref = _lp(links, gamma, lo, None)
    if (rho is not None and rho >= 1.0) or res.status != 0:
        if rho is not None:
            d = gamma / links.direct_gain
            df = d[:, None] * links.cross_gain[:, links.tx]
            w, v = np.linalg.eig(df.T)
            perron = np.abs(v[:, int(np.argmax(np.abs(w)))])
            involved = np.flatnonzero(perron > 1e-6 * perron.max())
        else:
            involved = np.arange(links.num_links)
        bad = tuple(names[i] for i in involved)
        rho_txt = "" if rho is None else f" (ρ(DF) = {rho:.4f} ≥ 1)"
        return InfeasibleDirective(
            f"min_sinr_db infeasible: links {', '.join(bad)} cannot all reach γ = {gamma_db.max():.2f} dB at any "
            f"power level{rho_txt}", links=bad, constraint="min_sinr_db", value=float(gamma_db.max()))
    p_free = np.zeros(len(lo))
    p_free[links.transmitters] = res.x * p_ref
    over_nodes = {int(n) for n in links.transmitters if p_free[n] > hi[n] * (1 + 1e-9)}
    involved = [i for i, t in enumerate(links.tx) if int(t) in over_nodes] or list(range(links.num_links))
    bad = tuple(names[i] for i in involved)
    need = ", ".join(f"{node_ids[n]} {10 * np.log10(p_free[n] * 1e3):.2f} dBm" for n in sorted(over_nodes))
    return InfeasibleDirective(
        f"min_sinr_db infeasible within the power box: links {', '.join(bad)} need γ = "
        f"{gamma_db.max():.2f} dB but the least powers exceed p_max ({need})",
        links=bad, constraint="min_sinr_db", value=float(gamma_db.max()))


def solve_min_power_lp(links: LinkSet, gamma: np.ndarray, p_lo_w: np.ndarray, p_hi_w: np.ndarray,
                       names: tuple[str, ...], node_ids: tuple[str, ...]) -> np.ndarray:
    """(N,) least-total-power vector meeting SINR_l ≥ γ_l (HiGHS); 0 W at non-transmitting nodes.

    Raises `InfeasibleDirective` naming the links and γ when no powers in the box meet the floors.
    """
    res, p_ref = _lp(links, gamma, p_lo_w, p_hi_w)
    if res.status != 0:
        raise _diagnose(links, gamma, p_lo_w, p_hi_w, names, node_ids)
    p = np.zeros(len(p_lo_w))
    p[links.transmitters] = np.clip(res.x * p_ref, p_lo_w[links.transmitters], p_hi_w[links.transmitters])
    return p
