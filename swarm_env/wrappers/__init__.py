"""Wrappers that change how the environment is seen (not what it simulates)."""

from swarm_env.wrappers.flat import FlatParallelEnv

__all__ = ["FlatParallelEnv"]
