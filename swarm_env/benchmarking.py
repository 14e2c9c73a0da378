"""What every benchmark script prints beside a figure that has a target: ``MISSED`` when it misses.

A table of timings is read at a glance; a figure over its budget must stand out (the 10-obstacle
radio update once took 25.7 ms against its < 20 ms target and nothing said so). One helper, so
every benchmark marks the same way: `target_mark` for a table column, `with_target` for a line.
"""

from __future__ import annotations

import math
from typing import Literal

MISSED = "MISSED"
MET = ""
Better = Literal["lower", "higher"]


def misses_target(value: float, target: float | None, better: Better = "lower") -> bool:
    """True when ``value`` misses ``target``: not below it (``better="lower"``, a time: "< 20 ms"), or
    below it (``better="higher"``, a rate: "at least 30x"). An undefined value (NaN) misses; no
    target (None) is never missed."""
    if target is None:
        return False
    if better not in ("lower", "higher"):
        raise ValueError(f"better: got {better!r}; allowed: 'lower', 'higher'")
    if not math.isfinite(value):
        return True
    return not value < target if better == "lower" else value < target


def target_mark(value: float, target: float | None, better: Better = "lower") -> str:
    """`MISSED` when the value misses its target, else an empty string (for a table column)."""
    return MISSED if misses_target(value, target, better) else MET


def with_target(text: str, value: float, target: float | None, better: Better = "lower") -> str:
    """``text`` followed by ``  MISSED`` when ``value`` misses ``target`` (for a line of output)."""
    mark = target_mark(value, target, better)
    return f"{text}  {mark}" if mark else text
