"""Rewards from the control objective, and how they are split among the agents.

Objectives (network-wide value U each period, only active sessions count):

* ``max_log_rate``: U = Σ_s ln(max(r_s, 1 bit/s) / 1 kbit/s), r_s the delivered throughput —
  the paper's max Σ log rate (proportional fairness).
* ``min_power``: U = −Σ_i p_i[mW]·1[i transmitted] − ρ·Σ_s max(0, 1 − r_s / r_min,s) with
  ρ = Σ_i p_max,i[mW]: the paper's min Σ p subject to the sessions' minimum rates, the QoS
  constraint as a penalty as costly as the whole swarm at full power.
* ``max_sum_rate``: U = Σ_s r_s / 1 kbit/s.

Per-agent split: ``shared`` gives every agent U/N (a cooperative game); ``local`` gives each
session's term in equal parts to the nodes on its current path (the source alone while the route
is broken) and each power term to the node that spent it. Both splits sum to U.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

RATE_REFERENCE_BPS = 1_000.0
RATE_FLOOR_BPS = 1.0


def floored_log_utility(throughput_bps: Sequence[float]) -> float:
    """Σ_s ln(max(r_s, 1 bit/s) / 1 kbit/s): the ``max_log_rate`` value of per-session rates, finite for a
    starved session (the report's and the references' Σ ln r)."""
    r = np.maximum(np.asarray(throughput_bps, dtype=float), RATE_FLOOR_BPS)
    return float(np.sum(np.log(r / RATE_REFERENCE_BPS)))


def session_terms(objective: str, throughput_bps: np.ndarray, active: np.ndarray,
                  min_rate_bps: np.ndarray, power_penalty_weight: float) -> np.ndarray:
    """Each session's contribution to U (0 for inactive sessions)."""
    thr = np.asarray(throughput_bps, dtype=float)
    if objective == "max_log_rate":
        terms = np.log(np.maximum(thr, RATE_FLOOR_BPS) / RATE_REFERENCE_BPS)
    elif objective == "max_sum_rate":
        terms = thr / RATE_REFERENCE_BPS
    elif objective == "min_power":
        terms = -power_penalty_weight * np.maximum(0.0, 1.0 - thr / np.asarray(min_rate_bps, dtype=float))
    else:
        raise ValueError(f"objective: got {objective!r}")
    return np.where(np.asarray(active, dtype=bool), terms, 0.0)


def node_terms(objective: str, tx_power_w: np.ndarray, transmitted: np.ndarray) -> np.ndarray:
    """Each node's own contribution to U (only ``min_power`` has one); leading axes allowed."""
    if objective != "min_power":
        return np.zeros(np.shape(tx_power_w))
    return -np.asarray(tx_power_w, dtype=float) * 1e3 * np.asarray(transmitted, dtype=bool)


def objective_value(objective: str, throughput_bps: np.ndarray, active: np.ndarray, min_rate_bps: np.ndarray,
                    tx_power_w: np.ndarray, transmitted: np.ndarray, p_max_w: np.ndarray) -> float:
    weight = float(np.sum(p_max_w) * 1e3)
    return float(np.sum(session_terms(objective, throughput_bps, active, min_rate_bps, weight))
                 + np.sum(node_terms(objective, tx_power_w, transmitted)))


def split_rewards(objective: str, split: str, throughput_bps: np.ndarray, active: np.ndarray,
                  min_rate_bps: np.ndarray, tx_power_w: np.ndarray, transmitted: np.ndarray,
                  p_max_w: np.ndarray, paths: Sequence[Sequence[int]]) -> np.ndarray:
    """Per-node rewards whose sum is the objective value U."""
    n = len(tx_power_w)
    weight = float(np.sum(p_max_w) * 1e3)
    per_session = session_terms(objective, throughput_bps, active, min_rate_bps, weight)
    per_node = node_terms(objective, tx_power_w, transmitted)
    if split == "shared":
        return np.full(n, (per_session.sum() + per_node.sum()) / n)
    rewards = per_node.copy()
    for s, path in enumerate(paths):
        members = np.asarray(path, dtype=int)
        rewards[members] += per_session[s] / len(members)
    return rewards
