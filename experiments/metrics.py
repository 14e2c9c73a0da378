"""From a `controllers.Trace` to the numbers a table holds: one summary per run and one row per step.

Throughput metric: the mean network throughput (sum over sessions of the bits delivered to the
destinations per period) over the last ``window`` control periods of the run (default 20 of 60),
after the controllers have converged. Timing: the controller's compute per control period is the
sum of every agent's ``act`` wall time (all nodes run in one process here; on drones they run in
parallel, so the per-node figure is that sum over N).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers import Trace
from experiments.spec import RunSpec
from swarm_env.scenario import Scenario

SETTLE_TOLERANCE = 0.1  # ±10 % of the final level
SETTLE_SMOOTH_PERIODS = 3


def jain_index(rates: np.ndarray) -> float:
    """Jain's fairness index (Σx)²/(n·Σx²): 1 when all sessions get the same rate, 1/n when one gets all."""
    x = np.asarray(rates, dtype=float)
    denom = len(x) * float(np.sum(x * x))
    return float(np.sum(x) ** 2 / denom) if denom > 0 else float("nan")


def settling_time_s(series: np.ndarray, dt_s: float, window: int, tol: float = SETTLE_TOLERANCE) -> float:
    """First time after which the smoothed series stays within ±tol of its final-window mean (NaN if never)."""
    x = np.asarray(series, dtype=float)
    if len(x) == 0:
        return float("nan")
    k = min(SETTLE_SMOOTH_PERIODS, len(x))
    smooth = np.convolve(x, np.ones(k) / k, mode="valid")
    final = float(np.mean(x[-window:]))
    band = tol * abs(final) if final != 0 else tol
    outside = np.nonzero(np.abs(smooth - final) > band)[0]
    if len(outside) == 0:
        return k * dt_s
    first_inside = int(outside[-1]) + 1
    if first_inside >= len(smooth):
        return float("nan")
    return (first_inside + k) * dt_s


def _per_step(trace: Trace) -> dict[str, np.ndarray]:
    snaps = trace.snapshots
    act = np.array([sum(t.values()) for t in trace.act_time_s])
    failures = np.array([sum(1 for s in st.values() if isinstance(s, dict) and not s.get("ok", True))
                         for st in trace.status])
    return {
        "time_s": np.array([s.time_s for s in snaps]),
        "network_throughput_bps": trace.network_throughput_bps(),
        "tx_power_total_w": np.array([float(np.sum(s.tx_power_w)) for s in snaps]),
        "objective_value": trace.objective(),
        "active_sessions": np.array([int(np.sum(s.session_active)) for s in snaps]),
        "act_s": act,
        "env_step_s": np.asarray(trace.step_time_s, dtype=float),
        "policy_failures": failures,
    }


def _detail(trace: Trace, scenario: Scenario) -> dict[str, Any]:
    snaps = trace.snapshots
    start = np.array([n.position_m for n in scenario.nodes], dtype=float)
    return {
        "node_ids": list(scenario.node_ids),
        "roles": [n.role for n in scenario.nodes],
        "session_ids": [s.id for s in scenario.sessions],
        "time_s": [float(s.time_s) for s in snaps],
        "positions_m": [start.round(3).tolist()] + [np.round(s.positions_m, 3).tolist() for s in snaps],
        "tx_power_dbm": [np.round(10 * np.log10(np.maximum(s.tx_power_w, 1e-15)) + 30, 3).tolist() for s in snaps],
        "source_rate_bps": [np.round(s.source_rate_bps, 1).tolist() for s in snaps],
        "session_throughput_bps": [np.round(s.session_throughput_bps, 1).tolist() for s in snaps],
        "session_active": [s.session_active.astype(int).tolist() for s in snaps],
        "forwarded_bps": [np.round(s.forwarded_bps.sum(axis=0), 1).tolist() for s in snaps],
        "airtime": [np.round(s.airtime, 4).tolist() for s in snaps],
        "final_paths": [list(p) if p is not None else None for p in snaps[-1].paths] if snaps else [],
        "bounds_m": [list(scenario.bounds.min_m), list(scenario.bounds.max_m)],
    }


def summarize_trace(trace: Trace, spec: RunSpec, scenario: Scenario, detail: bool = False) -> dict[str, Any]:
    """The run's record: ``summary`` (one table row), ``steps`` (per-step rows), optional ``detail``."""
    steps = _per_step(trace)
    n_steps = len(trace.snapshots)
    window = max(1, min(spec.window, n_steps))
    tail = slice(n_steps - window, n_steps)
    sessions = trace.throughput_bps() if n_steps else np.zeros((0, len(scenario.sessions)))
    session_tail = sessions[tail].mean(axis=0) if n_steps else np.zeros(len(scenario.sessions))
    n_agents = len(scenario.nodes)
    summary: dict[str, Any] = {
        **{k: v for k, v in spec.params().items() if k not in ("extra",)},
        "key": spec.key,
        "label": spec.label,
        "params_hash": spec.params_hash,
        "layers": " ".join(spec.layers),
        "num_nodes": n_agents,
        "num_sessions": len(scenario.sessions),
        "steps_run": n_steps,
        "window_periods": window,
        "throughput_bps": float(np.mean(steps["network_throughput_bps"][tail])) if n_steps else float("nan"),
        "throughput_std_bps": float(np.std(steps["network_throughput_bps"][tail])) if n_steps else float("nan"),
        "min_session_throughput_bps": float(np.min(session_tail)) if len(session_tail) else float("nan"),
        "jain_fairness": jain_index(session_tail),
        "tx_power_total_w": float(np.mean(steps["tx_power_total_w"][tail])) if n_steps else float("nan"),
        "objective_value": float(np.mean(steps["objective_value"][tail])) if n_steps else float("nan"),
        "settle_s": settling_time_s(steps["network_throughput_bps"], scenario.control_period_s, window),
        "act_s_per_step": float(np.mean(steps["act_s"])) if n_steps else float("nan"),
        "act_s_per_node_step": float(np.mean(steps["act_s"])) / n_agents if n_steps else float("nan"),
        "env_step_s": float(np.mean(steps["env_step_s"])) if n_steps else float("nan"),
        "policy_failures": int(np.sum(steps["policy_failures"])),
    }
    for j, value in enumerate(session_tail):
        if j < 8:  # a few per-session columns; large swarms keep only the aggregate
            summary[f"session{j}_throughput_bps"] = float(value)
    rows = [{"step": i + 1, **{k: float(v[i]) for k, v in steps.items()}} for i in range(n_steps)]
    record: dict[str, Any] = {"summary": summary, "steps": rows}
    if detail:
        record["detail"] = _detail(trace, scenario)
    return record
