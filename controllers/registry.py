"""Policies by name: the built-in schemes and any user class registered under a name."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from controllers.base import Policy

PolicyFactory = Callable[..., Policy]
_FACTORIES: dict[str, PolicyFactory] = {}


def register_policy(name: str, factory: PolicyFactory, *, overwrite: bool = False) -> None:
    """Make ``make_policies(name, env)`` build one ``factory(**options)`` per agent."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name: got {name!r}; allowed: a non-empty string")
    if name in _FACTORIES and not overwrite:
        raise ValueError(f"name: policy {name!r} is already registered; pass overwrite=True to replace it")
    if not callable(factory):
        raise ValueError(f"factory: got {factory!r}; allowed: a class or callable returning a Policy")
    _FACTORIES[name] = factory


def policy_names() -> tuple[str, ...]:
    return tuple(sorted(_FACTORIES))


def make_policies(name: str, env: Any, directive: Any = None, **options: Any) -> dict[str, Policy]:
    """One fresh policy per agent of ``env`` for the scheme ``name``."""
    if name not in _FACTORIES:
        raise ValueError(f"controller: got {name!r}; allowed: {', '.join(policy_names())}")
    factory = _FACTORIES[name]
    if directive is not None:
        options = {**options, "directive": directive}
    policies = {agent: factory(**options) for agent in env.possible_agents}
    for agent, policy in policies.items():
        if not isinstance(policy, Policy):
            raise TypeError(f"controller {name!r}: the object built for {agent!r} has no reset()/act()")
    return policies
