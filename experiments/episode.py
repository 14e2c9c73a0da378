"""Running one `RunSpec` in a worker: build the env and the policies, run, and summarize.

One run is ``controllers.run_episode(env, controllers.make_policies(name, env, **options), seed)``
on ``swarm_env.parallel_env(scenario, physics=..., max_periods=..., message_size=...)``. The message
size is found per scenario and scheme: policies raise at reset when the env's message is too small,
naming the size they need (SwarmControl, JOTP, Best Response do), and that size is used. Runs with a live objective
switch step through `experiments.events.run_with_events` instead, which records the same `Trace`.
"""

from __future__ import annotations

import dataclasses
import re
import time
from typing import Any

import controllers
import swarm_env
from controllers.base import spec_for
from decomposition.directive import Directive
from experiments.events import ObjectiveSwitch, run_with_events
from experiments.metrics import summarize_trace
from experiments.spec import RunSpec, UsageError, resolve_scenario
from experiments.store import git_revision
from swarm_env.scenario import Scenario

SCENARIO_SCHEMES = ("swarmcontrol", "jotp")  # compile node programs from the scenario's configuration
DIRECTIVE_SCHEMES = ("swarmcontrol",)  # take the operator's directive (objective, layers)
MODEL_SCHEMES = ("rl",)  # load a trained model: the ``model`` option
MESSAGE_SIZE_ERROR = re.compile(r"message_size: got \d+; allowed: >= (\d+)")
RESIZE_ATTEMPTS = 3
DEFAULT_MESSAGE_SIZE = 8


def default_layers(scenario: Scenario) -> tuple[str, ...]:
    """SwarmControl's default directive layers (`controllers.swarmcontrol.default_directive`): motion
    where some node may fly, the MAC layer in the FDM world, physical, network and transport."""
    from controllers.swarmcontrol import default_directive

    return tuple(default_directive(scenario).layers)


def build_scenario(spec: RunSpec) -> Scenario:
    """The named scenario, with session ``stop_session`` stopped at ``stop_s`` when asked (Fig. 8)."""
    scenario = resolve_scenario(spec.scenario)
    if spec.stop_session is not None and spec.stop_s is not None:
        sessions = list(scenario.sessions)
        if not 0 <= spec.stop_session < len(sessions):
            raise UsageError(f"stop_session: got {spec.stop_session}; allowed: 0..{len(sessions) - 1} on "
                             f"{spec.scenario}")
        sessions[spec.stop_session] = dataclasses.replace(sessions[spec.stop_session], stop_s=float(spec.stop_s))
        scenario = dataclasses.replace(scenario, sessions=tuple(sessions))
    return scenario


def directive_for(objective: str, spec: RunSpec, scenario: Scenario) -> Directive:
    layers = spec.layers or default_layers(scenario)
    constraints = {"min_sinr_db": float(spec.min_sinr_db)} if objective == "min_power" else {}
    return Directive(objective=objective, layers=tuple(layers), constraints=constraints)


def policy_options(spec: RunSpec, env: Any) -> dict[str, Any]:
    """The options each scheme needs: the scenario, the directive, or the model path."""
    options: dict[str, Any] = dict(spec.extra)
    if spec.controller in SCENARIO_SCHEMES:
        options["scenario"] = env.scenario
    if spec.controller in DIRECTIVE_SCHEMES:
        options["directive"] = directive_for(spec.objective, spec, env.scenario)
    if spec.controller in MODEL_SCHEMES and spec.model is not None:
        options["model"] = spec.model
    return options


def needed_size(error: Exception) -> int | None:
    """The size a policy asks for in its ``message_size: got G; allowed: >= N ...`` error, else None."""
    match = MESSAGE_SIZE_ERROR.search(str(error))
    return int(match.group(1)) if match else None


def required_message_size(spec: RunSpec, env: Any) -> int:
    """The message size the scheme needs on this scenario: what its first agent's reset asks for.

    Policies check the env's ``message_size`` at reset and raise naming the size they need; a
    trained model (``meta.message_size``, the ``rl`` scheme) needs the size it was trained with; a
    scheme that needs none keeps the env's size. (`execute` retries with a larger size should
    another agent need more.)
    """
    policies = controllers.make_policies(spec.controller, env, **policy_options(spec, env))
    agent = env.possible_agents[0]
    trained = getattr(getattr(policies[agent], "meta", None), "message_size", None)
    if isinstance(trained, int):  # a trained model (rl) fixes the layout it was trained on
        return trained
    try:
        policies[agent].reset(agent, spec_for(env, agent))
    except ValueError as exc:
        size = needed_size(exc)
        if size is None:
            raise
        return size
    return int(env.layout.message_size)


def settled_message_size(spec: RunSpec, scenario: Scenario) -> int:
    """`required_message_size` asked again at the size it named, until the first agent's reset accepts
    it (a policy may check its parts in turn: the program's message, then what it appends)."""
    size = DEFAULT_MESSAGE_SIZE
    for _ in range(RESIZE_ATTEMPTS):
        needed = required_message_size(spec, make_env(spec, scenario, size))
        if needed == size:
            break
        size = needed
    return size


def make_env(spec: RunSpec, scenario: Scenario, message_size: int) -> Any:
    return swarm_env.parallel_env(scenario, physics=spec.physics, max_periods=spec.periods,
                                  message_size=message_size, objective=spec.objective)


def _run(spec: RunSpec, scenario: Scenario, message_size: int) -> tuple[Any, list[dict[str, Any]]]:
    env = make_env(spec, scenario, message_size)
    try:
        policies = controllers.make_policies(spec.controller, env, **policy_options(spec, env))
        events = []
        if spec.switch_objective is not None and spec.switch_s is not None:
            directive = directive_for(spec.switch_objective, spec, scenario)
            step = max(1, round(spec.switch_s / scenario.control_period_s))
            events.append(ObjectiveSwitch(step=step, objective=spec.switch_objective, directive=directive))
        if events or spec.max_seconds is not None:
            return run_with_events(env, policies, seed=spec.seed, events=events, max_seconds=spec.max_seconds)
        return controllers.run_episode(env, policies, seed=spec.seed), []
    finally:
        env.close()


def execute(spec: RunSpec) -> dict[str, Any]:
    """Run ``spec`` and return its result record: summary, per-step rows and (optionally) detail arrays."""
    start = time.perf_counter()
    scenario = build_scenario(spec)
    message_size = spec.message_size
    if message_size is None:
        message_size = required_message_size(spec, make_env(spec, scenario, DEFAULT_MESSAGE_SIZE))
    for attempt in range(RESIZE_ATTEMPTS):
        try:
            trace, event_log = _run(spec, scenario, message_size)
            break
        except ValueError as exc:
            size = needed_size(exc)
            if spec.message_size is not None or size is None or size <= message_size or attempt == RESIZE_ATTEMPTS - 1:
                raise
            message_size = size
    wall_s = time.perf_counter() - start
    record = summarize_trace(trace, spec, scenario, detail=spec.detail)
    busy_s = float(sum(sum(t.values()) for t in trace.act_time_s) + sum(trace.step_time_s))
    record["summary"].update({"message_size": int(message_size), "wall_s": wall_s, "setup_s": wall_s - busy_s,
                              "git_revision": git_revision()})
    if spec.controller in DIRECTIVE_SCHEMES:  # the layers the directive optimized (the default resolved)
        record["summary"]["layers"] = " ".join(spec.layers or default_layers(scenario))
    record["events"] = event_log
    return record
