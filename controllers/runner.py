"""Running an episode with one policy per agent, and the trace experiments and tests read."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from controllers.base import Policy, spec_for
from swarm_env.environment.snapshot import Snapshot


@dataclass
class Trace:
    """Everything that happened: the true state after each step, the actions, rewards and timings."""

    snapshots: list[Snapshot] = field(default_factory=list)
    actions: list[dict[str, Any]] = field(default_factory=list)
    rewards: list[dict[str, float]] = field(default_factory=list)
    act_time_s: list[dict[str, float]] = field(default_factory=list)  # per step, per agent
    step_time_s: list[float] = field(default_factory=list)  # env.step wall time
    status: list[dict[str, Any]] = field(default_factory=list)  # policies' own reports (e.g. solver failures)
    budget_stop: dict[str, Any] | None = None  # set when ``max_seconds`` ended the episode early

    def throughput_bps(self) -> np.ndarray:
        """(T, S) delivered rate per session per step."""
        return np.array([s.session_throughput_bps for s in self.snapshots])

    def network_throughput_bps(self) -> np.ndarray:
        return self.throughput_bps().sum(axis=1)

    def objective(self) -> np.ndarray:
        return np.array([s.objective_value for s in self.snapshots])


EventHook = Callable[[int, Any, Mapping[str, Policy]], None]


def run_episode(env: Any, policies: Mapping[str, Policy], seed: int | None = None, *, max_steps: int | None = None,
                progress: bool = False, events: Mapping[int, EventHook] | None = None,
                max_seconds: float | None = None) -> Trace:
    """Reset ``env`` with ``seed``, configure every policy, and step until truncation (or ``max_steps``).

    ``events``: step index -> ``hook(step, env, policies)``, called before the policies act at that
    step — an operator's mid-mission action (fail a node, push a new directive to every node).
    ``max_seconds``: end after the first step at which that much wall time (reset included) has
    passed; ``trace.budget_stop`` then says when.
    """
    began = time.perf_counter()
    missing = [a for a in env.possible_agents if a not in policies]
    if missing:
        raise ValueError(f"policies: no policy for agents {missing}; allowed: a mapping with every agent")
    observations, _ = env.reset(seed=seed)
    for agent in env.possible_agents:
        policies[agent].reset(agent, spec_for(env, agent))
    trace = Trace()
    total = env.max_periods if max_steps is None else min(max_steps, env.max_periods)
    bar = tqdm(total=total, desc=f"{env.scenario.name}", unit="step", disable=not progress, leave=False)
    while env.agents and len(trace.snapshots) < total:
        hook = (events or {}).get(len(trace.snapshots))
        if hook is not None:
            hook(len(trace.snapshots), env, policies)
        actions, timings, status = {}, {}, {}
        for agent in env.agents:
            start = time.perf_counter()
            actions[agent] = policies[agent].act(observations[agent])
            timings[agent] = time.perf_counter() - start
            report = getattr(policies[agent], "status", None)
            if callable(report):
                status[agent] = report()
        start = time.perf_counter()
        observations, rewards, _, _, _ = env.step(actions)
        trace.step_time_s.append(time.perf_counter() - start)
        trace.snapshots.append(env.snapshot())
        trace.actions.append(actions)
        trace.rewards.append(rewards)
        trace.act_time_s.append(timings)
        trace.status.append(status)
        bar.update(1)
        elapsed = time.perf_counter() - began
        if max_seconds is not None and elapsed > max_seconds and len(trace.snapshots) < total:
            trace.budget_stop = {"step": len(trace.snapshots), "max_seconds": max_seconds, "elapsed_s": elapsed}
            break
    bar.close()
    return trace
