"""`solve_centralized`: the NCP the distributed programs solve, solved centrally (MATH.md §3).

Layer by layer: fixed routes and positions give a convex (min_power: LP) or SCALE-convexified
(max_log_rate, max_sum_rate) problem; "network" adds enumeration over candidate route combinations
(exact within the candidates); "motion" adds multi-start local search over free nodes' positions
(best known, not certified). Past ``LARGE_LINKS`` links the SCALE surrogates are solved by
an augmented Lagrangian with L-BFGS-B instead of cvxpy (see `decomposition.reference.large`).

Measured (max_log_rate, fixed min-hop routes, one start, 2 shared CPU cores, `swarm(n, S)`):
8 nodes / 4 links 0.06 s (cvxpy) vs 0.4 s (AL); 36 / 35 links 0.7 s vs 5.3 s, same U to 1e-6;
100 / 78 links 7.2 s vs 15.8 s, same U to 2e-6 (Clarabel needed the shorter-step retry);
200 / 136 links cvxpy 33 s stops after 3 inaccurate solves at U = 124.852, AL 8.6 s reaches 125.332;
300 / 228 links cvxpy 23 s, 2 inaccurate solves, U = 177.856, AL 11.5 s reaches 183.327.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from decomposition.directive import Directive
from decomposition.reference.common import (
    CentralizedSolution,
    InfeasibleDirective,
    exact_capacity_bps,
    feasible_rates,
    link_names,
    power_box_w,
)
from decomposition.reference.large import solve_rates_penalty
from decomposition.reference.log_rate import ScaleProblem, normalise, solve_rates_scale, structure_key
from decomposition.reference.min_power import sinr_targets, solve_min_power_lp
from decomposition.reference.motion import GainModel, MotionRegion, optimize_positions, separation_violation
from decomposition.reference.routes import candidate_next_hops
from decomposition.state import LinkSet, NetworkState
from swarm_env.network.routing import trace_session_paths
from swarm_env.scenario import Scenario

LARGE_LINKS = 150  # cvxpy's compile dominates beyond this (MATH.md §3.1, §6)
RATE_FLOOR_BPS = 1.0  # r_s ≥ 1 bit/s keeps log r finite when the directive sets no floor


def _rate_box(directive: Directive, scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    src, _ = scenario.session_endpoints()
    ids = scenario.node_ids
    lo = np.array([max(RATE_FLOOR_BPS, float(directive.constraint("min_rate_bps", ids[s], 0.0) or 0.0)) for s in src])
    return lo, np.full(len(src), scenario.channel.raw_bit_rate_bps)


def _fixed(directive: Directive, scenario: Scenario, state: NetworkState, starts: int, seed: int,
           tol: float, large_links: int) -> CentralizedSolution:
    """The fixed-routes, fixed-positions problem; raises `InfeasibleDirective`."""
    t0 = time.perf_counter()
    links = LinkSet.from_state(state, scenario)
    names = link_names(links, scenario)
    p_lo, p_hi = power_box_w(directive, scenario)
    common = dict(next_hop=state.next_hop.copy(), positions_m=state.positions_m.copy(), link_names=names)
    if directive.objective == "min_power":
        gamma = sinr_targets(directive, scenario, links, names)
        p = solve_min_power_lp(links, gamma, p_lo, p_hi, names, scenario.node_ids)
        cap = exact_capacity_bps(links, p, scenario)
        r_lo, _ = _rate_box(directive, scenario)
        rates, _ = feasible_rates(links, np.where(r_lo > RATE_FLOOR_BPS, r_lo, 0.0), cap)
        return CentralizedSolution(
            "min_power", float(p.sum()), p, rates, sinr=links.sinr(p), capacity_bps=cap, iterations=1,
            status="optimal", method="LP (HiGHS): g_l·p_tx − γ_l·F_l·p ≥ γ_l·N over the power box",
            wall_time_s=time.perf_counter() - t0, details={"gamma_linear": gamma}, **common)
    # only active sessions carry traffic and enter U; inactive ones get rate 0
    active = np.asarray(state.session_active, dtype=bool)
    all_links, links = links, replace(links, routing=links.routing[:, active])
    r_lo_all, r_hi_all = _rate_box(directive, scenario)
    r_lo, r_hi = r_lo_all[active], r_hi_all[active]
    if links.num_links > large_links:
        sol, info = solve_rates_penalty(links, scenario, p_lo, p_hi, r_lo, r_hi, directive.objective,
                                        starts=starts, seed=seed, tol=tol)
        method = "SCALE, surrogates by augmented Lagrangian/L-BFGS-B (large instance)"
    else:
        sol, info = solve_rates_scale(links, scenario, p_lo, p_hi, r_lo, r_hi, directive.objective,
                                      starts=starts, seed=seed, tol=tol)
        method = "SCALE, exp-cone surrogates in cvxpy/Clarabel (DPP, compiled once)"
        # Clarabel can stall (InsufficientProgress) or answer inaccurately deep in the low-SINR regime; a
        # stalled SCALE run then "converges" early. Then the augmented-Lagrangian path runs too, and the
        # better point is kept (unless cvxpy proved the floors infeasible).
        failed = not np.isfinite(sol.value) and "infeasible" not in sol.status
        if failed or "inaccurate" in sol.status:
            alt, alt_info = solve_rates_penalty(links, scenario, p_lo, p_hi, r_lo, r_hi, directive.objective,
                                                starts=starts, seed=seed, tol=tol)
            if alt.value > sol.value:
                method = f"SCALE, surrogates by augmented Lagrangian/L-BFGS-B (Clarabel: {sol.status})"
                sol, info = alt, alt_info
    if not np.isfinite(sol.value):
        raise InfeasibleDirective(f"no start found rates ≥ min_rate_bps on links {', '.join(names)} ({sol.status})",
                                  links=names, constraint="min_rate_bps", value=float(r_lo.max()))
    cap = exact_capacity_bps(links, sol.power_w, scenario)
    rates, overload = feasible_rates(links, sol.rate_bps, cap)
    short = np.flatnonzero(active)[rates < r_lo * (1 - 1e-6)]
    if short.size:  # only the penalty path gets here: it returns a point even when the floors are infeasible
        bad = tuple(names[i] for i in np.flatnonzero(all_links.routing[:, short].sum(axis=1) > 0))
        raise InfeasibleDirective(f"min_rate_bps not met on the exact model for sessions "
                                  f"{', '.join(scenario.sessions[i].id for i in short)} (links {', '.join(bad)})",
                                  links=bad, constraint="min_rate_bps", value=float(r_lo.max()))
    value = float(np.sum(np.log(rates))) if directive.objective == "max_log_rate" else float(np.sum(rates))
    info = {**info, "surrogate_value": sol.value, "history": sol.history}
    full_rates = np.zeros(len(active))
    full_rates[active] = rates
    return CentralizedSolution(directive.objective, value, sol.power_w, full_rates, sinr=links.sinr(sol.power_w),
                               capacity_bps=cap, iterations=sol.iterations, status=sol.status, method=method,
                               wall_time_s=time.perf_counter() - t0, max_overload=overload, details=info, **common)


def _better(a: CentralizedSolution | None, b: CentralizedSolution) -> bool:
    if a is None:
        return True
    return b.value < a.value if b.objective == "min_power" else b.value > a.value


def _over_routes(directive: Directive, scenario: Scenario, state: NetworkState, tables: Sequence[np.ndarray],
                 starts: int, seed: int, tol: float, large_links: int) -> CentralizedSolution:
    """Best feasible solution over the route tables; the first table's infeasibility if none is."""
    best: CentralizedSolution | None = None
    first_error: InfeasibleDirective | None = None
    iterations = 0
    for table in tables:
        try:
            sol = _fixed(directive, scenario, replace(state, next_hop=np.asarray(table, dtype=np.int64)),
                         starts, seed, tol, large_links)
        except InfeasibleDirective as err:
            first_error = first_error or err
            continue
        iterations += sol.iterations
        if _better(best, sol):
            best = sol
    if best is None:
        assert first_error is not None
        if len(tables) > 1:
            raise InfeasibleDirective(f"all {len(tables)} route combinations infeasible; first: {first_error}",
                                      links=first_error.links, constraint=first_error.constraint,
                                      value=first_error.value)
        raise first_error
    if len(tables) > 1:
        best = replace(best, iterations=iterations, method=f"{best.method}; best of {len(tables)} route combinations")
    return best


def solve_centralized(directive: Directive, scenario: Scenario, state: NetworkState, *, starts: int | None = None,
                      seed: int = 0, route_candidates: Sequence[np.ndarray] | None = None, k_paths: int = 10,
                      max_hops: int = 4, max_combinations: int = 400, tol: float = 1e-6,
                      motion_rounds: int = 2, large_links: int = LARGE_LINKS) -> CentralizedSolution:
    """The centralized reference optimum of ``directive`` on ``scenario`` from ``state``.

    ``starts``: SCALE power starts (default 3) or, with "motion", position starts (default 8: the
    initial layout plus random ones). ``route_candidates``: next-hop tables to choose among when
    "network" is a layer (default: k-shortest-path combinations). With "motion", routes and positions
    alternate for ``motion_rounds`` rounds (routes chosen at the current layout, then positions for
    those routes). Raises `InfeasibleDirective` naming the links and the constraint.
    """
    t0 = time.perf_counter()
    if directive.objective not in ("min_power", "max_log_rate", "max_sum_rate"):
        raise ValueError(f"unknown objective {directive.objective!r}")
    rate_starts = 3 if starts is None or directive.optimizes("motion") else int(starts)

    def tables_at(st: NetworkState) -> list[np.ndarray]:
        if not directive.optimizes("network"):
            return [st.next_hop]
        if route_candidates is not None:
            return [np.asarray(t) for t in route_candidates]
        return candidate_next_hops(directive, scenario, st, k=k_paths, max_hops=max_hops,
                                   max_combinations=max_combinations)

    best = _over_routes(directive, scenario, state, tables_at(state), rate_starts, seed, tol, large_links)
    if not directive.optimizes("motion"):
        return replace(best, wall_time_s=time.perf_counter() - t0)
    region = MotionRegion.from_directive(directive, scenario)
    if region.free.size == 0:
        return replace(best, wall_time_s=time.perf_counter() - t0, method=best.method + "; no free node to move")
    gains = GainModel(scenario, state, seed)
    evals = 0
    compiled: dict[tuple[bytes, ...], ScaleProblem] = {}
    p_lo, p_hi = power_box_w(directive, scenario)
    r_lo, r_hi = _rate_box(directive, scenario)

    def rate_value(st: NetworkState) -> float:
        """Exact U at a layout: one SCALE run from full power on a problem compiled once per route
        table (only ln F̃ and the offsets change with positions), then the exact-model rates."""
        active = np.asarray(st.session_active, dtype=bool)
        links = LinkSet.from_state(st, scenario)
        links = replace(links, routing=links.routing[:, active])
        norm = normalise(links, scenario, p_lo, p_hi, drop_below=0.0)  # fixed pattern across layouts
        key = structure_key(links, norm)
        if key not in compiled:
            compiled[key] = ScaleProblem(links, norm, r_lo[active], r_hi[active], directive.objective)
        prob = compiled[key]
        prob.set_gains(links, norm)
        sol = prob.solve(norm.y_hi, tol=max(tol, 1e-5))
        if not np.isfinite(sol.value):
            raise InfeasibleDirective("rate floors infeasible at this layout", constraint="min_rate_bps")
        rates, _ = feasible_rates(links, sol.rate_bps, exact_capacity_bps(links, sol.power_w, scenario))
        if np.any(rates < r_lo[active] * (1 - 1e-6)):
            raise InfeasibleDirective("rate floors not met at this layout", constraint="min_rate_bps")
        return float(np.sum(np.log(rates))) if directive.objective == "max_log_rate" else float(np.sum(rates))

    try:
        for _ in range(motion_rounds):
            routes = best.next_hop

            def cost(pos: np.ndarray, routes: np.ndarray = routes) -> float:
                st = replace(state, positions_m=pos, gain=gains.gain(pos), next_hop=routes)
                try:
                    if directive.objective == "min_power":
                        return _fixed(directive, scenario, st, 1, seed, tol, large_links).value
                    return -rate_value(st)
                except InfeasibleDirective:
                    return _infeasibility_measure(directive, scenario, st)

            pos, _, n_evals = optimize_positions(cost, best.positions_m, region,
                                                 starts=8 if starts is None else int(starts), seed=seed)
            evals += n_evals
            pos = _park_idle_nodes(pos, best.positions_m, routes, scenario, region)
            moved = replace(state, positions_m=pos, gain=gains.gain(pos), next_hop=routes)
            try:
                tables = tables_at(moved)
            except ValueError:  # the new layout leaves some session without a path in range: keep routes
                tables = [routes]
            if not any(np.array_equal(t, routes) for t in tables):
                tables = [routes, *tables]
            cand = _over_routes(directive, scenario, moved, tables, rate_starts, seed, tol, large_links)
            if not _better(best, cand):
                break
            best = cand
    finally:
        gains.close()
    return replace(best, wall_time_s=time.perf_counter() - t0, iterations=best.iterations + evals,
                   method=best.method + f"; motion: multi-start Nelder–Mead ({evals} evaluations), best known")


def _park_idle_nodes(pos: np.ndarray, before: np.ndarray, routes: np.ndarray, scenario: Scenario,
                     region: MotionRegion) -> np.ndarray:
    """Free nodes on no route do not enter the objective, so a random start leaves them anywhere;
    put them back where they were when that keeps the separation."""
    src, dst = scenario.session_endpoints()
    on_route = set()
    for path in trace_session_paths(routes, src, dst):
        on_route.update(path or [])
    out = pos.copy()
    for i in region.free:
        if int(i) not in on_route:
            trial = out.copy()
            trial[i] = before[i]
            sep = region.min_separation_m
            if separation_violation(trial, sep) <= separation_violation(out, sep):
                out = trial
    return out


def _infeasibility_measure(directive: Directive, scenario: Scenario, state: NetworkState) -> float:
    """A graded cost for infeasible layouts, above any feasible one: 1e3 + Σ_l shortfall (dB) at full power."""
    links = LinkSet.from_state(state, scenario)
    _, p_hi = power_box_w(directive, scenario)
    if directive.objective == "min_power":
        need = sinr_targets(directive, scenario, links, link_names(links, scenario))
    else:
        need = np.ones(links.num_links)
    p = np.zeros(scenario.num_nodes)
    p[links.transmitters] = p_hi[links.transmitters]
    short = 10.0 * np.log10(need) - 10.0 * np.log10(np.maximum(links.sinr(p), 1e-300))
    return 1e3 + float(np.sum(np.maximum(short, 0.0))) + (0.0 if math.isfinite(short.sum()) else 1e3)
