"""The scenario registry: the paper's scenarios by name, plus any a user registers.

    >>> from swarm_env import scenarios
    >>> scenarios.names()[:3]
    ('s1', 's2', 's3')
    >>> sc = scenarios.get("toy")
"""

from __future__ import annotations

from swarm_env.scenarios.registry import describe, get, names, register, unregister

# importing the modules registers the paper's scenarios and the generated swarms
from swarm_env.scenarios import paper as _paper  # noqa: F401  isort: skip
from swarm_env.scenarios import fdm_world as _fdm_world  # noqa: F401  isort: skip
from swarm_env.scenarios.generated import swarm  # isort: skip

__all__ = ["describe", "get", "names", "register", "swarm", "unregister"]
