"""The bridge's error type: bad configuration names the field and the values it may take."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


class BridgeError(ValueError):
    """Invalid bridge configuration or input (a field, its value and what it may hold)."""


def bridge_error(field: str, value: Any, allowed: str | Iterable[Any]) -> BridgeError:
    if not isinstance(allowed, str):
        allowed = ", ".join(repr(a) for a in allowed)
    return BridgeError(f"{field}: got {value!r}; allowed: {allowed}")
