"""Episodes with scheduled changes: live objective switching (the operator re-programs the network).

Fig. 8-style experiments change the directive mid-run. `run_with_events` runs
`controllers.run_episode` with an event hook per `ObjectiveSwitch`, applied before its step: the
env scores the new objective (`SwarmParallelEnv.set_objective`) and every policy that can be re-programmed
(``set_directive``) recompiles its node program. The wall time of re-programming all nodes is
logged: it is our counterpart of the paper's "< 3 s" reconfiguration.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from controllers import Policy, Trace, run_episode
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
    """`controllers.run_episode` with ``events`` applied before their steps; returns (trace, log).

    With ``max_seconds`` the episode ends after the first step at which that much wall time (reset
    included) has passed; the log then says so.
    """
    log: list[dict[str, Any]] = []
    by_step: dict[int, list[ObjectiveSwitch]] = {}
    for event in sorted(events, key=lambda e: e.step):
        by_step.setdefault(max(int(event.step), 0), []).append(event)

    def hook_for(batch: list[ObjectiveSwitch]):
        def hook(step: int, env: Any, policies: Mapping[str, Policy]) -> None:
            log.extend(_apply(env, policies, event) for event in batch)
        return hook

    trace = run_episode(env, policies, seed=seed, progress=progress, max_seconds=max_seconds,
                        events={step: hook_for(batch) for step, batch in by_step.items()})
    if trace.budget_stop is not None:
        log.append({**trace.budget_stop, "kind": "budget_stop"})
    return trace, log
