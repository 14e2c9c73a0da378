"""The "motion" layer: best-known positions of the free nodes by multi-start local search.

Gains as functions of positions are non-convex (G ∝ d^−η, walls are piecewise constant), and so is
the separation constraint, so no convex reformulation exists (MATH.md §2, §3.3). The reference runs
bounded Nelder–Mead over the free (non-hold, non-ground) nodes' coordinates from the initial layout
and from random layouts, with the inner fixed-position problem (the min-power LP or SCALE) as the
objective, and keeps the best. The value is **best known, not certified global**. The per-step
speed limit is not applied: the reference is the configuration the swarm should reach, not one step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from decomposition.directive import Directive
from decomposition.state import NetworkState
from swarm_env.radio.model import RadioModel
from swarm_env.radio.pathloss import distance_gain, pairwise_squared_distance_m2
from swarm_env.scenario import Scenario


@dataclass(frozen=True)
class MotionRegion:
    """Where free nodes may go: the room shrunk by 1 m (or the directive's geofence), altitude 1–6 m."""

    free: np.ndarray  # (F,) node indices
    lo: np.ndarray  # (F, 3)
    hi: np.ndarray  # (F, 3)
    min_separation_m: float

    @classmethod
    def from_directive(cls, directive: Directive, scenario: Scenario) -> MotionRegion:
        held = set(directive.hold)
        free = np.array([i for i, n in enumerate(scenario.nodes) if n.movable and n.id not in held], dtype=int)
        lo_room = np.asarray(scenario.bounds.min_m, dtype=float) + 1.0
        hi_room = np.asarray(scenario.bounds.max_m, dtype=float) - 1.0
        lo_rows, hi_rows = [], []
        for i in free:
            nid = scenario.node_ids[i]
            lo = np.maximum(lo_room, np.asarray(directive.constraint("geofence_min_m", nid, lo_room), dtype=float))
            hi = np.minimum(hi_room, np.asarray(directive.constraint("geofence_max_m", nid, hi_room), dtype=float))
            lo[2] = max(lo[2], float(directive.constraint("min_altitude_m", nid, 1.0)))
            hi[2] = min(hi[2], float(directive.constraint("max_altitude_m", nid, 6.0)))
            lo_rows.append(lo)
            hi_rows.append(np.maximum(hi, lo))
        sep = float(directive.constraint("min_separation_m", None, scenario.flight.min_separation_m))
        shape = (len(free), 3)
        return cls(free, np.array(lo_rows).reshape(shape), np.array(hi_rows).reshape(shape), sep)


class GainModel:
    """Gains at new positions. The scenario's radio model (walls, distance law) with shadowing seed
    ``seed`` when it reproduces the state's gains; otherwise the state's gains rescaled by the distance
    law alone, G(π) = G_state·g_d(π)/g_d(π_state) (shadowing and walls frozen at the state's layout)."""

    def __init__(self, scenario: Scenario, state: NetworkState, seed: int) -> None:
        mins, maxs, loss = scenario.obstacle_arrays()
        self.params = scenario.channel
        self.state = state
        self.model: RadioModel | None = RadioModel(scenario.channel, mins, maxs, loss)
        self.model.reset(scenario.num_nodes, np.random.default_rng(seed))
        here = np.asarray(self.model.gain(state.positions_m), dtype=float)
        if not np.allclose(here, state.gain, rtol=1e-5, atol=0.0):
            self.close()
            d0 = distance_gain(pairwise_squared_distance_m2(state.positions_m, np.float64), self.params)
            self.ratio = np.divide(state.gain, d0, out=np.zeros_like(state.gain), where=d0 > 0)

    def gain(self, positions_m: np.ndarray) -> np.ndarray:
        if self.model is not None:
            return np.asarray(self.model.gain(positions_m), dtype=float)
        g = distance_gain(pairwise_squared_distance_m2(positions_m, np.float64), self.params) * self.ratio
        np.fill_diagonal(g, 0.0)
        return g

    def close(self) -> None:
        if self.model is not None:
            self.model.close()
            self.model = None


def separation_violation(positions_m: np.ndarray, min_sep_m: float) -> float:
    """Σ_{i<j} max(0, d_safe − d_ij)²."""
    d = np.sqrt(pairwise_squared_distance_m2(positions_m, np.float64))
    iu = np.triu_indices(len(positions_m), 1)
    return float(np.sum(np.maximum(0.0, min_sep_m - d[iu]) ** 2))


def optimize_positions(cost: Callable[[np.ndarray], float], initial_m: np.ndarray, region: MotionRegion, *,
                       starts: int, seed: int, max_evals: int = 600) -> tuple[np.ndarray, float, int]:
    """Best-known (positions, cost, evaluations) over ``starts`` bounded Nelder–Mead runs.

    ``cost(positions)`` is the inner problem's value to minimise (inf when infeasible); a separation
    penalty 1e6·(1 + |cost|)·violation keeps nodes apart. Start 0 is the initial layout.
    """
    rng = np.random.default_rng(seed)
    free = region.free
    bounds = list(zip(region.lo.ravel(), region.hi.ravel(), strict=True))
    evals = 0

    def layout(u: np.ndarray) -> np.ndarray:
        pos = initial_m.copy()
        pos[free] = np.clip(u.reshape(-1, 3), region.lo, region.hi)
        return pos

    def penalised(u: np.ndarray) -> float:
        nonlocal evals
        evals += 1
        pos = layout(u)
        c = cost(pos)
        viol = separation_violation(pos, region.min_separation_m)
        return c + 1e6 * (1.0 + abs(c)) * viol if np.isfinite(c) else 1e30 * (1.0 + viol)

    best_u = np.clip(initial_m[free], region.lo, region.hi).ravel()
    best = penalised(best_u)
    x0s = [best_u] + [rng.uniform(region.lo, region.hi).ravel() for _ in range(max(starts, 1) - 1)]
    for x0 in x0s:
        res = minimize(penalised, x0, method="Nelder-Mead", bounds=bounds,
                       options={"maxfev": max_evals, "xatol": 1e-3, "fatol": 1e-12, "adaptive": True})
        if res.fun < best:
            best, best_u = float(res.fun), res.x
    return layout(best_u), best, evals
