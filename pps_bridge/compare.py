"""The pure-simulation reference run a bridge run is compared with: same scenario, controller, seed."""

from __future__ import annotations

from typing import Any

import numpy as np

import swarm_env
from controllers import make_policies, run_episode
from controllers.runner import Trace
from pps_bridge.setup import controller_options, env_options


def simulate(scenario: str, controller: str, seed: int, periods: int, message_size: int = 64,
             message_loss: float = 0.0, **policy_options: Any) -> Trace:
    """`controllers.run_episode` on the kinematic backend, as the bridge's nodes configure themselves
    (``message_loss``: the environment's own loss of neighbor messages, for lossy comparisons)."""
    env = swarm_env.parallel_env(scenario, **env_options(message_size, message_loss=message_loss))
    try:
        policies = make_policies(controller, env, **controller_options(controller, env.scenario, **policy_options))
        return run_episode(env, policies, seed=seed, max_steps=periods)
    finally:
        env.close()


def pure_simulation(scenario: str, controller: str, seed: int, periods: int, message_size: int = 64,
                    message_loss: float = 0.0, **policy_options: Any) -> np.ndarray:
    """Network throughput (bit/s) per period of `simulate`."""
    return simulate(scenario, controller, seed, periods, message_size, message_loss,
                    **policy_options).network_throughput_bps()


def tail_mean(values: Any, last: int = 5) -> float:
    """Mean of the last ``last`` values (the "ends at" figure both runs are compared by)."""
    v = np.asarray(values, dtype=float)
    return float(np.mean(v[-last:]))
