"""Episodes with scheduled changes: live objective switching (the operator re-programs the network).

`controllers.run_episode` runs a fixed configuration; Fig. 8-style experiments change the directive
mid-run. `run_with_events` steps the env the same way and records the same `controllers.Trace`,
applying each `ObjectiveSwitch` before its step: the env scores the new objective
(`SwarmParallelEnv.set_objective`) and every policy that can be re-programmed
(``set_directive``) recompiles its node program. The wall time of re-programming all nodes is
logged: it is our counterpart of the paper's "< 3 s" reconfiguration.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from tqdm import tqdm

from controllers import Policy, Trace
from controllers.base import spec_for
from decomposition.directive import Directive


@dataclass(frozen=True)
class ObjectiveSwitch:
    """Before control period ``step`` (0-based), switch to ``objective`` (policies get ``directive``)."""

    step: int
    objective: str
    directive: Directive


def _apply(env: Any, policies: Mapping[str, Policy], event: ObjectiveSwitch) -> dict[str, Any]:
    start = time.perf_counter()
    env.set_objective(event.objective)
    reprogrammed = 0
    for agent in env.possible_agents:
        setter = getattr(policies[agent], "set_directive", None)
        if callable(setter):
            setter(event.directive)
            reprogrammed += 1
    return {"step": event.step, "kind": "objective_switch", "objective": event.objective,
            "reprogrammed_nodes": reprogrammed, "reconfig_wall_s": time.perf_counter() - start}


def run_with_events(env: Any, policies: Mapping[str, Policy], seed: int | None,
                    events: Sequence[ObjectiveSwitch] = (), progress: bool = False,
                    max_seconds: float | None = None) -> tuple[Trace, list[dict[str, Any]]]:
    """Like `controllers.run_episode`, with ``events`` applied before their steps; returns (trace, log).

    With ``max_seconds`` the episode ends after the first step at which that much wall time (reset
    included) has passed; the log then says so.
    """
    began = time.perf_counter()
    missing = [a for a in env.possible_agents if a not in policies]
    if missing:
        raise ValueError(f"policies: no policy for agents {missing}; allowed: a mapping with every agent")
    observations, _ = env.reset(seed=seed)
    for agent in env.possible_agents:
        policies[agent].reset(agent, spec_for(env, agent))
    pending = sorted(events, key=lambda e: e.step)
    trace, log = Trace(), []
    bar = tqdm(total=env.max_periods, desc=env.scenario.name, unit="step", disable=not progress, leave=False)
    while env.agents and len(trace.snapshots) < env.max_periods:
        while pending and pending[0].step <= len(trace.snapshots):
            log.append(_apply(env, policies, pending.pop(0)))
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
        if max_seconds is not None and time.perf_counter() - began > max_seconds and len(trace.snapshots) < \
                env.max_periods:
            log.append({"step": len(trace.snapshots), "kind": "budget_stop", "max_seconds": max_seconds,
                        "elapsed_s": time.perf_counter() - began})
            break
    bar.close()
    return trace, log
