"""The PettingZoo environment and its parts (spaces, observations, rewards, rendering)."""

from swarm_env.env.config import OBJECTIVES, EnvConfig
from swarm_env.env.parallel import SwarmParallelEnv
from swarm_env.env.snapshot import Snapshot

__all__ = ["OBJECTIVES", "EnvConfig", "Snapshot", "SwarmParallelEnv"]
