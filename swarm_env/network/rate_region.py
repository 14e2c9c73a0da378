"""The best source rates for fixed link goodputs when every node has one time-shared radio.

With routes, powers and sub-bands fixed, the paper's FDM world fixes every link's goodput g_l (who is
on the air does not depend on the rates). A node's radio serves its out-links one at a time, so the
rates a configuration can carry are those with Σ_{s through i} r_s / g_{i, next_s(i)} ≤ 1 at every
transmitter i — the capacity region the optimizers' one-capacity-per-link model overstates. This
module solves max Σ ln r (SLSQP over y = ln r) or max Σ r (HiGHS LP) over that region exactly.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
from scipy.optimize import linprog, minimize

RATE_UNIT_BPS = 1_000.0  # Σ ln(r / 1 kbit/s), the unit the reports use
RATE_OBJECTIVES = ("log_rate", "sum_rate")


DEAD_LINK_BPS = 1e-3  # a link slower than this carries nothing (the data plane's cut-off)


def airtime_matrix(paths: Sequence[tuple[int, ...]], goodput: dict[tuple[int, int], float]) -> tuple[np.ndarray, bool]:
    """(transmitters, sessions) airtime per bit/s: A[i, s] = 1 / g(i → next_s(i)); False when a route
    link carries nothing."""
    a, live = _airtime(paths, goodput)
    return a, bool(np.all(live))


def _airtime(paths: Sequence[tuple[int, ...]], goodput: dict[tuple[int, int], float]) -> tuple[np.ndarray, np.ndarray]:
    """A as above over the live sessions' links, and which sessions are live (every link carries)."""
    nodes = sorted({i for p in paths for i in p[:-1]})
    row = {i: j for j, i in enumerate(nodes)}
    a = np.zeros((len(nodes), len(paths)))
    live = np.ones(len(paths), dtype=bool)
    for s, p in enumerate(paths):
        for i, k in itertools.pairwise(p):
            g = goodput[(i, k)]
            if g <= DEAD_LINK_BPS:
                live[s] = False
                a[:, s] = 0.0
                break
            a[row[i], s] += 1.0 / g
    return a, live


def best_rates(paths: Sequence[tuple[int, ...]], goodput: dict[tuple[int, int], float], lo: np.ndarray,
               hi: np.ndarray, objective: str) -> tuple[float, np.ndarray]:
    """The exact best source rates for fixed goodputs: every radio's airtime A·r ≤ 1, lo ≤ r ≤ hi.

    Returns (objective value, rates). For log_rate a session whose route has a dead link (or floors
    that do not fit) gives −inf with the floor rates. For sum_rate such a session is starved (rate 0:
    it delivers nothing whatever its source sends) and the others share the radios.
    """
    if objective not in RATE_OBJECTIVES:
        raise ValueError(f"objective: got {objective!r}; allowed: {', '.join(RATE_OBJECTIVES)}")
    a, live = _airtime(paths, goodput)
    if objective == "sum_rate":
        rates = np.zeros(len(lo))
        if not live.any() or np.any(a[:, live] @ lo[live] > 1.0 + 1e-12):
            return 0.0, rates
        res = linprog(-np.ones(int(live.sum())), A_ub=a[:, live], b_ub=np.ones(a.shape[0]),
                      bounds=list(zip(lo[live], hi[live], strict=True)), method="highs")
        rates[live] = np.clip(res.x, lo[live], hi[live])
        return float(np.sum(rates)), rates
    if not live.all() or np.any(a @ lo > 1.0 + 1e-12):
        return -math.inf, lo.copy()
    # max Σ ln r over y = ln r: concave objective, convex constraints A·e^y ≤ 1
    y0 = np.log(lo)
    cons = {"type": "ineq", "fun": lambda y: 1.0 - a @ np.exp(y), "jac": lambda y: -a * np.exp(y)[None, :]}
    res = minimize(lambda y: -np.sum(y), y0, jac=lambda y: -np.ones_like(y), constraints=[cons],
                   bounds=list(zip(np.log(lo), np.log(hi), strict=True)), method="SLSQP",
                   options={"ftol": 1e-12, "maxiter": 200})
    rates = np.clip(np.exp(res.x), lo, hi)
    # shrink onto the feasible set if the solver stopped a hair outside it
    load = float(np.max(a @ rates))
    if load > 1.0:
        rates = np.maximum(rates / load, lo)
    return float(np.sum(np.log(rates / RATE_UNIT_BPS))), rates
