"""argparse ``type=`` checks for the package's command lines: a bad value stops the parse with one line.

    parser.add_argument("--repeats", type=integer(1), default=20)
    parser.add_argument("--sim-seconds", type=number(above=0, unit="s"), default=5.0)

A value outside its range (or not a number) ends in ``argparse``'s usage line and
``error: argument --repeats: got '0'; allowed: an integer >= 1``, exit status 2, before anything
runs, instead of a traceback from deep inside the run (``max() arg is an empty sequence``, ``math
domain error``). Numbers must also be finite: ``nan`` and ``inf`` pass ``float()`` but no range.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = ["integer", "integers", "number"]


def _note(text: str) -> str:
    return f" ({text})" if text else ""


def _int_range(minimum: int | None, maximum: int | None) -> str:
    if minimum is not None and maximum is not None:
        return f"in [{minimum}, {maximum}]"
    if minimum is not None:
        return f">= {minimum}"
    if maximum is not None:
        return f"<= {maximum}"
    return ""


def _parse_int(text: str, minimum: int | None, maximum: int | None) -> int | None:
    """``text`` as an integer in range, or None."""
    try:
        value = int(text)
    except ValueError:
        return None
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        return None
    return value


def integer(minimum: int | None = None, maximum: int | None = None, note: str = "") -> Callable[[str], int]:
    """An integer in ``[minimum, maximum]`` (either bound may be open-ended); ``note`` says what it counts."""
    allowed = " ".join(filter(None, ("an integer", _int_range(minimum, maximum)))) + _note(note)

    def parse(text: str) -> int:
        value = _parse_int(text, minimum, maximum)
        if value is None:
            raise argparse.ArgumentTypeError(f"got {text!r}; allowed: {allowed}")
        return value

    parse.__name__ = "integer"
    return parse


def integers(minimum: int | None = None, maximum: int | None = None, note: str = "") -> Callable[[str], list[int]]:
    """A comma-separated list of at least one integer in ``[minimum, maximum]`` (``1,2``)."""
    allowed = " ".join(filter(None, ("comma-separated integers", _int_range(minimum, maximum)))) + _note(note)

    def parse(text: str) -> list[int]:
        values = [_parse_int(part.strip(), minimum, maximum) for part in text.split(",") if part.strip()]
        if not values or None in values:
            raise argparse.ArgumentTypeError(f"got {text!r}; allowed: {allowed}")
        return values  # type: ignore[return-value]

    parse.__name__ = "integers"
    return parse


def number(*, above: float | None = None, minimum: float | None = None, maximum: float | None = None,
           unit: str = "") -> Callable[[str], float]:
    """A finite number ``> above`` and/or ``>= minimum``, ``<= maximum``; ``unit`` is named in the message."""
    bounds = [f"> {above:g}" if above is not None else "", f">= {minimum:g}" if minimum is not None else "",
              f"<= {maximum:g}" if maximum is not None else ""]
    allowed = " ".join(filter(None, ("a finite number", " and ".join(filter(None, bounds))))) + _note(unit)

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        ok = math.isfinite(value) and (above is None or value > above) and (minimum is None or value >= minimum) \
            and (maximum is None or value <= maximum)
        if not ok:
            raise argparse.ArgumentTypeError(f"got {text!r}; allowed: {allowed}")
        return value

    parse.__name__ = "number"
    return parse
