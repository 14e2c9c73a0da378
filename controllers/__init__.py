"""Pluggable per-agent controllers: one `Policy` per node, seeing only its own observation.

    import controllers, swarm_env
    env = swarm_env.parallel_env("s1", physics="kinematic")
    trace = controllers.run_episode(env, controllers.make_policies("best_response", env), seed=0)
"""

from controllers.base import Policy, PolicySpec, SessionInfo, hover_action, spec_for
from controllers.best_response import BestResponse
from controllers.jotp import JOTPPolicy
from controllers.no_control import NoControl
from controllers.registry import make_policies, policy_names, register_policy
from controllers.rl_policy import RLPolicy  # torch is imported only when a model is loaded
from controllers.runner import Trace, run_episode
from controllers.swarmcontrol import SwarmControlPolicy

register_policy("no_control", NoControl)
register_policy("best_response", BestResponse)
register_policy("swarmcontrol", SwarmControlPolicy)
register_policy("jotp", JOTPPolicy)
register_policy("rl", RLPolicy)  # make_policies("rl", env, model="run/model.zip")

__all__ = [
    "BestResponse",
    "JOTPPolicy",
    "NoControl",
    "Policy",
    "PolicySpec",
    "RLPolicy",
    "SessionInfo",
    "SwarmControlPolicy",
    "Trace",
    "hover_action",
    "make_policies",
    "policy_names",
    "register_policy",
    "run_episode",
    "spec_for",
]
