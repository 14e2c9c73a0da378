"""JSON-over-UDP datagrams between the nodes and the radio-medium emulator (loopback, unauthenticated:
the medium stands for the physical air, not for a network a drone trusts)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

MAX_DATAGRAM = 65507


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def encode(message: dict[str, Any]) -> bytes:
    data = json.dumps(_plain(message), separators=(",", ":"), allow_nan=False).encode()
    if len(data) > MAX_DATAGRAM:
        raise ValueError(f"datagram: {len(data)} bytes; allowed: <= {MAX_DATAGRAM}")
    return data


def decode(data: bytes) -> dict[str, Any] | None:
    """The message, or None for anything that is not a JSON object with a string ``t`` field."""
    try:
        msg = json.loads(data.decode())
    except (UnicodeDecodeError, ValueError):
        return None
    if not isinstance(msg, dict) or not isinstance(msg.get("t"), str):
        return None
    return msg
