"""The register plane: Network State tables LUT_L0/L1/L3/L4 and Numerical Solution tables LUT_S0…S4.

Each table maps a key (``"position_m"``, ``"gain_db"``, ...) to a timestamped `Entry`. Rules:

* one writer per key: the first component that writes a key owns it; another writer raises
  (two drivers silently fighting over ``next_hop`` is the bug this prevents);
* readers never block writers for long and never see a half-written value: a write replaces the
  entry object under a lock, values are copied on write and handed out read-only;
* staleness: `get(key, max_age_s=...)` raises `StaleEntryError` when the entry is older than allowed,
  `is_fresh` asks without raising. Time comes from an injectable clock (``time.monotonic``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pps_bridge.errors import BridgeError, bridge_error

STATE_TABLES = ("LUT_L0", "LUT_L1", "LUT_L3", "LUT_L4")
SOLUTION_TABLES = ("LUT_S0", "LUT_S1", "LUT_S2", "LUT_S3", "LUT_S4")
TABLES = STATE_TABLES + SOLUTION_TABLES


class StaleEntryError(BridgeError):
    """A register entry is missing or older than the reader accepts."""


class WriterConflictError(BridgeError):
    """A second component tried to write a key another component owns."""


def _frozen(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        out = np.array(value, copy=True)
        out.setflags(write=False)
        return out
    if isinstance(value, (list, tuple)) and value and all(isinstance(x, (int, float, np.number)) for x in value):
        out = np.asarray(value)
        out.setflags(write=False)
        return out
    return value


@dataclass(frozen=True)
class Entry:
    """One value with the time it was written and its writer."""

    value: Any
    time_s: float
    writer: str


class Table:
    """One LUT: keys → entries, one writer per key, safe for concurrent readers."""

    def __init__(self, name: str, clock: Callable[[], float] = time.monotonic) -> None:
        self.name = name
        self._clock = clock
        self._lock = threading.Lock()
        self._entries: dict[str, Entry] = {}
        self._owners: dict[str, str] = {}

    def write(self, key: str, value: Any, writer: str, time_s: float | None = None) -> Entry:
        if not isinstance(key, str) or not key:
            raise bridge_error(f"{self.name} key", key, "a non-empty string")
        entry = Entry(_frozen(value), self._clock() if time_s is None else float(time_s), writer)
        with self._lock:
            owner = self._owners.setdefault(key, writer)
            if owner != writer:
                raise WriterConflictError(f"{self.name}.{key}: owned by {owner!r}; {writer!r} may not write it")
            self._entries[key] = entry
        return entry

    def write_many(self, values: dict[str, Any], writer: str, time_s: float | None = None) -> None:
        """Write several keys with one timestamp (a driver's whole measurement at once)."""
        stamp = self._clock() if time_s is None else float(time_s)
        for key, value in values.items():
            self.write(key, value, writer, stamp)

    def entry(self, key: str) -> Entry | None:
        with self._lock:
            return self._entries.get(key)

    def age_s(self, key: str) -> float:
        e = self.entry(key)
        return float("inf") if e is None else self._clock() - e.time_s

    def is_fresh(self, key: str, max_age_s: float) -> bool:
        return self.age_s(key) <= max_age_s

    def get(self, key: str, max_age_s: float | None = None, default: Any = ...) -> Any:
        """The value of ``key``; raises `StaleEntryError` if missing (no default) or older than ``max_age_s``."""
        e = self.entry(key)
        if e is None:
            if default is not ...:
                return default
            raise StaleEntryError(f"{self.name}.{key}: never written; known keys: {sorted(self.keys())}")
        if max_age_s is not None and self._clock() - e.time_s > max_age_s:
            if default is not ...:
                return default
            raise StaleEntryError(f"{self.name}.{key}: {self._clock() - e.time_s:.3f} s old; allowed: <= {max_age_s} s")
        return e.value

    def keys(self) -> Iterable[str]:
        with self._lock:
            return tuple(self._entries)

    def snapshot(self) -> dict[str, Entry]:
        with self._lock:
            return dict(self._entries)


class RegisterPlane:
    """All nine tables of one node, sharing one clock."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self.tables = {name: Table(name, clock) for name in TABLES}

    def __getitem__(self, name: str) -> Table:
        if name not in self.tables:
            raise bridge_error("table", name, TABLES)
        return self.tables[name]

    def oldest_age_s(self, table: str, keys: Iterable[str]) -> float:
        """Age of the oldest of ``keys`` in ``table`` (inf if any is missing)."""
        t = self[table]
        return max((t.age_s(k) for k in keys), default=0.0)
