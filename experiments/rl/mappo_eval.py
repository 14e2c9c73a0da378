"""The per-session geometric-mean rate exp(U/S) of a scheme on evaluation seeds (the MAPPO report's metric).

U = Σ_s ln(max(r_s, 1 bit/s) / 1 kbit/s), r_s the session's throughput averaged over the last
``window`` periods of the episode (`experiments.reference_gap.floored_log_rate`, the ranking's Σ ln r);
exp(U/S) is then the geometric mean of the session rates in kbit/s. Every scheme runs in the Dict
env through `controllers.run_episode`: a trained model as the ``rl`` controller (own observation
only), the baselines through `experiments.episode.execute`, exactly as ``swarmcontrol compare`` runs
them (each with the message size it asks for).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

import controllers
import swarm_env
from experiments.reference_gap import floored_log_rate

BASELINE_SCHEMES = ("swarmcontrol", "best_response", "jotp", "no_control")
WINDOW = 20


@dataclass(frozen=True)
class EnvOptions:
    """The Dict env an evaluation runs in (scenario, episode length, objective, flight backend)."""

    scenario: str
    max_periods: int = 60
    objective: str = "max_log_rate"
    physics: str = "kinematic"


def geo_mean_kbps(session_rates_bps: Sequence[float]) -> float:
    """exp(U/S) in kbit/s for one episode's per-session window rates."""
    rates = list(session_rates_bps)
    return math.exp(floored_log_rate(rates) / len(rates))


def trace_geo_mean_kbps(trace: Any, window: int = WINDOW) -> float:
    tput = np.asarray(trace.throughput_bps())
    return geo_mean_kbps(tput[-min(window, len(tput)):].mean(axis=0))


def policy_geo_means(opts: EnvOptions, make: Callable[[Any], dict[str, Any]], seeds: Sequence[int],
                     message_size: int, window: int = WINDOW) -> list[float]:
    """exp(U/S) per seed of the policies ``make(env)`` builds, in the Dict env with ``message_size``."""
    out = []
    for seed in seeds:
        env = swarm_env.parallel_env(opts.scenario, physics=opts.physics, max_periods=opts.max_periods,
                                     message_size=message_size, objective=opts.objective)
        try:
            out.append(trace_geo_mean_kbps(controllers.run_episode(env, make(env), seed=int(seed)), window))
        finally:
            env.close()
    return out


def scheme_geo_means(opts: EnvOptions, scheme: str, seeds: Sequence[int], model: str | None = None,
                     window: int = WINDOW) -> list[float]:
    """exp(U/S) per seed of a named scheme, run as `experiments.episode.execute` runs it."""
    from experiments.episode import execute
    from experiments.spec import RunSpec

    out = []
    for seed in seeds:
        spec = RunSpec(study="mappo", scenario=opts.scenario, controller=scheme, seed=int(seed),
                       periods=opts.max_periods, physics=opts.physics, objective=opts.objective, model=model,
                       window=window)
        summary = execute(spec)["summary"]
        rates = [summary[f"session{j}_throughput_bps"] for j in range(summary["num_sessions"])]
        out.append(geo_mean_kbps(rates))
    return out


def ci95(values: Sequence[float]) -> tuple[float, float]:
    """(mean, half width of a t 95 % interval) over seeds."""
    from scipy import stats

    arr = np.asarray(values, dtype=float)
    if arr.size < 2:
        return float(arr.mean()), float("nan")
    half = float(stats.t.ppf(0.975, arr.size - 1) * arr.std(ddof=1) / math.sqrt(arr.size))
    return float(arr.mean()), half
