"""The PettingZoo environment and its parts (spaces, observations, rewards, rendering)."""

from swarm_env.environment.config import OBJECTIVES, EnvConfig
from swarm_env.environment.parallel import SwarmParallelEnv
from swarm_env.environment.snapshot import Snapshot
from swarm_env.lazy import lazy_submodules

__all__ = ["OBJECTIVES", "EnvConfig", "Snapshot", "SwarmParallelEnv"]

# the other submodules (environment.<name>) are imported on first access
__getattr__, __dir__ = lazy_submodules(__name__, __path__, globals())
