"""A name → scenario-factory registry. Factories build a fresh, validated `Scenario` on each call."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from pathlib import Path

from swarm_env.errors import ScenarioError, field_error
from swarm_env.scenario import Scenario

ScenarioFactory = Callable[[], Scenario]

_REGISTRY: dict[str, ScenarioFactory] = {}


def register(name: str, factory: ScenarioFactory | Scenario | str | Path, *, overwrite: bool = False) -> None:
    """Register a scenario under ``name``: a factory, a `Scenario`, or a path to a YAML/JSON file."""
    if not isinstance(name, str) or not name:
        raise field_error("name", name, "a non-empty string")
    if name in _REGISTRY and not overwrite:
        raise ScenarioError(f"name: scenario {name!r} is already registered; pass overwrite=True to replace it")
    if isinstance(factory, Scenario):
        scenario = factory
        _REGISTRY[name] = lambda: scenario
    elif isinstance(factory, (str, Path)):
        path = Path(factory)
        loaded = Scenario.load(path)
        _REGISTRY[name] = lambda: loaded
    elif callable(factory):
        _REGISTRY[name] = factory
    else:
        raise field_error("factory", factory, "a callable returning a Scenario, a Scenario, or a file path")


def unregister(name: str) -> None:
    if name not in _REGISTRY:
        raise field_error("name", name, names())
    del _REGISTRY[name]


def names() -> tuple[str, ...]:
    return tuple(sorted(_REGISTRY))


def get(name: str | Scenario) -> Scenario:
    """Look a scenario up by name (a `Scenario` passes through unchanged)."""
    if isinstance(name, Scenario):
        return name
    if name not in _REGISTRY:
        raise field_error("scenario", name, names())
    scenario = _REGISTRY[name]()
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"scenario {name!r}: its factory returned {type(scenario).__name__}, not a Scenario")
    return scenario


def describe(name: str) -> str:
    """The docstring of a registered scenario's factory (what it stands for, how it was built)."""
    if name not in _REGISTRY:
        raise field_error("scenario", name, names())
    return inspect.getdoc(_REGISTRY[name]) or get(name).description
