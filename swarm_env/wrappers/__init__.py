"""Wrappers that change how the environment is seen (not what it simulates)."""

from swarm_env.wrappers.flat import FlatParallelEnv
from swarm_env.wrappers.rl import RLActionSpace, RLParallelEnv, rl_env
from swarm_env.wrappers.rl_layout import RLLayout, check_compatible

__all__ = ["FlatParallelEnv", "RLActionSpace", "RLLayout", "RLParallelEnv", "check_compatible", "rl_env"]
