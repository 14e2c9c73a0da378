"""Shared records of the centralized reference: the solution, the infeasibility error, node limits.

The reference solves the same Network Control Problem the distributed programs solve (MATH.md §2-3),
on the same model (`decomposition.state.LinkSet`), so its value is the yardstick for their gap.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from decomposition.directive import Directive
from decomposition.state import LinkSet
from swarm_env.radio.capacity import fit_gap, shannon_capacity_bps
from swarm_env.scenario import Scenario
from swarm_env.units import dbm_to_w


class InfeasibleDirectiveError(ValueError):
    """The directive's constraints admit no operating point; names the links and the constraint."""

    def __init__(self, message: str, *, links: tuple[str, ...] = (), constraint: str = "",
                 value: float | None = None) -> None:
        super().__init__(message)
        self.links = links
        self.constraint = constraint
        self.value = value


@dataclass(frozen=True)
class CentralizedSolution:
    """The reference operating point. Powers are 0 W for nodes that transmit on no active link."""

    objective: str
    value: float  # Σ_i p_i in W (min_power), Σ_s log r_s (max_log_rate), Σ_s r_s in bit/s (max_sum_rate)
    power_w: np.ndarray  # (N,)
    rate_bps: np.ndarray  # (S,) feasible on the exact capacity model
    next_hop: np.ndarray  # (S, N)
    positions_m: np.ndarray  # (N, 3)
    link_names: tuple[str, ...]  # "A->C"
    sinr: np.ndarray  # (L,) linear
    capacity_bps: np.ndarray  # (L,) exact model min(W·log2(1+SINR/Γ), R_b)
    iterations: int
    status: str
    method: str
    wall_time_s: float
    max_overload: float = 0.0  # max_l load_l / c_l − 1 of the solver's own rates (≤ 0 when feasible)
    details: dict = field(default_factory=dict)


def link_names(links: LinkSet, scenario: Scenario) -> tuple[str, ...]:
    ids = scenario.node_ids
    return tuple(f"{ids[a]}->{ids[b]}" for a, b in zip(links.tx, links.rx, strict=True))


def power_box_w(directive: Directive, scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Per-node [p_min, p_max] in W: the scenario's radio limits, narrowed by the directive's."""
    lo_dbm, hi_dbm = scenario.power_limits_dbm()
    lo = np.array([max(lo_dbm[i], directive.constraint("p_min_dbm", nid, -np.inf))
                   for i, nid in enumerate(scenario.node_ids)])
    hi = np.array([min(hi_dbm[i], directive.constraint("p_max_dbm", nid, np.inf))
                   for i, nid in enumerate(scenario.node_ids)])
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        names = tuple(scenario.node_ids[i] for i in bad)
        raise InfeasibleDirective(f"empty power box (p_min_dbm > p_max_dbm) at nodes {', '.join(names)}",
                                  links=names, constraint="p_min_dbm/p_max_dbm")
    return dbm_to_w(lo), dbm_to_w(hi)


def exact_capacity_bps(links: LinkSet, power_w: np.ndarray, scenario: Scenario) -> np.ndarray:
    """c_l = min(W·log2(1 + SINR_l/Γ), R_b) at ``power_w``: the one capacity formula of the project."""
    gap = fit_gap(scenario.channel).gap_linear
    return shannon_capacity_bps(links.sinr(power_w), gap, scenario.channel)


def feasible_rates(links: LinkSet, rates_bps: np.ndarray, capacity_bps: np.ndarray) -> tuple[np.ndarray, float]:
    """Scale each session to its tightest link's capacity share: r̂_s = r_s·min_{l∈s} min(1, c_l/load_l).

    Returns the rates and the solver's own max overload max_l load_l/c_l − 1 before the scaling.
    """
    load = links.routing @ rates_bps
    ratio = np.where(load > 0, capacity_bps / np.maximum(load, 1e-300), np.inf)
    overload = float(np.max(1.0 / ratio) - 1.0) if len(ratio) else 0.0
    shrink = np.minimum(1.0, ratio)
    used = links.routing > 0
    factor = np.array([shrink[used[:, s]].min() if used[:, s].any() else 1.0 for s in range(len(rates_bps))])
    return rates_bps * factor, overload


InfeasibleDirective = InfeasibleDirectiveError  # the short name the framework's other parts use


def rate_gap(reference: CentralizedSolution, delivered_rate_bps: np.ndarray) -> float:
    """δ = exp((U* − U(r̂))/S) − 1 (MATH.md §3.5): the geometric-mean shortfall of delivered rates r̂
    against the reference's Σ log r*; 0 at the reference, 0.01 for a 1 % shortfall per session."""
    if reference.objective != "max_log_rate":
        raise ValueError("rate_gap compares Σ log r values: the reference must be a max_log_rate solution")
    r = np.asarray(delivered_rate_bps, dtype=float)
    if r.shape != reference.rate_bps.shape:
        raise ValueError(f"delivered_rate_bps must have shape {reference.rate_bps.shape}; got {r.shape}")
    with np.errstate(divide="ignore"):
        u = float(np.sum(np.log(r)))
    return float(np.expm1((reference.value - u) / r.size))
