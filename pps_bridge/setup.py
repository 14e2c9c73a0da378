"""Configuring one node from the mission configuration (scenario + role), as an operator would.

A node builds its `PolicySpec` exactly as `controllers.spec_for` does in simulation: it constructs a
local `swarm_env` environment of the scenario only to read the spaces and the layout (never any
other node's state), and the policy from the controller registry with the scenario as its static
configuration where the scheme needs it (SwarmControl and JOTP compile the directive for it).
"""

from __future__ import annotations

from typing import Any

import swarm_env
from controllers import make_policies, policy_names, spec_for
from controllers.base import Policy, PolicySpec
from pps_bridge.errors import bridge_error

NEEDS_SCENARIO = ("swarmcontrol", "jotp")
DEFAULT_MESSAGE_SIZE = 64


def env_options(message_size: int = DEFAULT_MESSAGE_SIZE, **extra: Any) -> dict[str, Any]:
    """The environment options every process of one swarm must share (they fix the spaces)."""
    return {"physics": "kinematic", "message_size": int(message_size), **extra}


def controller_options(controller: str, scenario: Any, **options: Any) -> dict[str, Any]:
    if controller in NEEDS_SCENARIO:
        options.setdefault("scenario", scenario)
    return options


def configure_node(scenario: str, agent: str | int, controller: str, options: dict[str, Any] | None = None,
                   **policy_options: Any) -> tuple[PolicySpec, Policy, Any]:
    """(spec, reset policy, scenario) of ``agent`` (id or index) running ``controller``."""
    env = swarm_env.parallel_env(scenario, **(options or env_options()))
    try:
        ids = list(env.possible_agents)
        if isinstance(agent, int) or (isinstance(agent, str) and agent.isdigit()):
            index = int(agent)
            if not 0 <= index < len(ids):
                raise bridge_error("agent", agent, f"an index in [0, {len(ids) - 1}] or one of {ids}")
            agent = ids[index]
        if agent not in ids:
            raise bridge_error("agent", agent, ids)
        if controller not in policy_names():
            raise bridge_error("controller", controller, policy_names())
        spec = spec_for(env, agent)
        policy = make_policies(controller, env, **controller_options(controller, env.scenario, **policy_options))[agent]
        policy.reset(agent, spec)
        return spec, policy, env.scenario
    finally:
        env.close()
