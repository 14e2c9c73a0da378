"""Error types with messages that name the bad field and the values it may take."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


class SwarmEnvError(ValueError):
    """Base class for every input error raised by ``swarm_env``.

    ``field`` is the bad field's path (``nodes[0].role``) where one is known, so a file reader can
    point at the line that holds it.
    """

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class ScenarioError(SwarmEnvError):
    """A scenario description is invalid."""


class ActionError(SwarmEnvError):
    """An action handed to the environment is invalid."""


class LayoutError(SwarmEnvError):
    """A model's or observation's slot layout does not fit the RL view it is used with."""


def field_error(
    field: str,
    value: Any,
    allowed: str | Iterable[Any],
    cls: type[SwarmEnvError] = ScenarioError,
) -> SwarmEnvError:
    """Build an error that says which field is wrong, what it holds and what it may hold."""
    if not isinstance(allowed, str):
        allowed = ", ".join(repr(a) for a in allowed)
    return cls(f"{field}: got {value!r}; allowed: {allowed}", field=field)
