"""swarm_env: a PettingZoo environment for self-optimizing drone networks.

    import swarm_env
    env = swarm_env.parallel_env(scenario="s1", physics="pybullet")
    observations, infos = env.reset(seed=0)

The world model (scenario, radio, network, flight, messages) lives in the sub-packages; it is the one
implementation every other part of SwarmControl uses.
"""

from __future__ import annotations

from typing import Any

from swarm_env import scenarios
from swarm_env.lazy import lazy_submodules
from swarm_env.scenario import Bounds, FlightLimits, NetworkParams, Node, Obstacle, Scenario, Session, SubBandPlan

__version__ = "0.1.0"

# swarm_env.wrappers, swarm_env.flight, ...: imported on first access (see swarm_env.lazy)
__getattr__, __dir__ = lazy_submodules(__name__, __path__, globals())


def parallel_env(scenario: str | Scenario = "s1", physics: str = "pybullet", **options: Any):
    """A PettingZoo `ParallelEnv` for a registered scenario name or a `Scenario`.

    Options (see `swarm_env.environment.EnvConfig`): objective, reward_split, max_periods (or max_cycles),
    message_size, message_loss, message_delay_steps, max_neighbors, neighbor_snr_db,
    control_range_snr_db, action_out_of_bounds, render_mode, battery_autonomy_s.
    """
    from swarm_env.environment.parallel import SwarmParallelEnv

    return SwarmParallelEnv(scenario, physics=physics, **options)


def rl_env(scenario: str | Scenario = "s1", physics: str = "kinematic", **options: Any):
    """The RL view of `parallel_env`: a PettingZoo `ParallelEnv` with fixed-size entity observations
    (own state, K neighbour slots, S session slots), an (S, K+1) next-hop ``action_mask``, actions as
    steps from a neutral action and metrics in ``infos`` (`swarm_env.wrappers.rl`).

    Options: neighbor_slots (8), session_slots (4), mask_violation ("clip" or "raise"),
    global_info (False), power_step_db (3.0), rate_step_octaves (1.0), and every `parallel_env`
    option. The physics defaults to the kinematic point mass (fast; pass physics="pybullet").
    """
    from swarm_env.wrappers.rl import RLParallelEnv

    return RLParallelEnv(scenario, physics=physics, **options)


def batched_env(scenario: str | Scenario = "s1", num_worlds: int = 1, backend: str = "numpy", device: Any = None,
                **options: Any):
    """B independent worlds of one scenario behind the RL view, stepped as array operations
    (`swarm_env.batched.rl_env`): every observation, action and reward carries a leading world
    axis, finished worlds reset on their own, and world k equals ``rl_env(scenario, **options)``
    reset with seed ``seed + k``. Options are `rl_env`'s (kinematic physics only)."""
    from swarm_env.batched.rl_env import BatchedRLEnv

    return BatchedRLEnv(scenario, num_worlds, backend=backend, device=device, **options)


def env(scenario: str | Scenario = "s1", physics: str = "pybullet", **options: Any):
    """The AEC version of `parallel_env` (through PettingZoo's converter)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(scenario, physics=physics, **options))


__all__ = [
    "Bounds",
    "FlightLimits",
    "NetworkParams",
    "Node",
    "Obstacle",
    "Scenario",
    "Session",
    "SubBandPlan",
    "batched_env",
    "env",
    "parallel_env",
    "rl_env",
    "scenarios",
]
