"""The PettingZoo environment and its parts (spaces, observations, rewards, rendering)."""

from swarm_env.environment.config import OBJECTIVES, EnvConfig
from swarm_env.environment.parallel import SwarmParallelEnv
from swarm_env.environment.snapshot import Snapshot

__all__ = ["OBJECTIVES", "EnvConfig", "Snapshot", "SwarmParallelEnv"]
