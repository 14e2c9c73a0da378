"""Operator logs: one structured line per event, ``key=value`` pairs, through python's `logging`.

Every bridge process (node, emulator, medium, demo) calls `configure_logging` once with its name and
the ``--log-level`` flag; the lines go to stderr or ``--log-file``. A line reads

    ts=2025-01-01T12:00:00.123Z level=WARNING proc=node2 logger=pps_bridge.supervisor
    event=supervisor_hold was=ok reason="solution stale" mode=OFFBOARD

(one line in the file)

so that ``grep event=supervisor_`` or any key=value parser (logfmt) finds what happened and why.
"""

from __future__ import annotations

import logging
import sys
import time
from typing import Any

LOG_LEVELS = ("debug", "info", "warning", "error")
_HANDLER_FLAG = "_pps_bridge_handler"


def _quote(value: Any) -> str:
    text = f"{value:.6g}" if isinstance(value, float) else str(value)
    if text == "" or any(c in text for c in ' ="\n'):
        return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    return text


class KeyValueFormatter(logging.Formatter):
    """``ts level proc logger event`` then the event's fields, each ``key=value`` (logfmt)."""

    def __init__(self, process: str) -> None:
        super().__init__()
        self.process = process

    def format(self, record: logging.LogRecord) -> str:
        ts = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created)) + f".{int(record.msecs):03d}Z"
        parts = [f"ts={ts}", f"level={record.levelname}", f"proc={_quote(self.process)}",
                 f"logger={record.name}", f"event={_quote(record.getMessage())}"]
        parts += [f"{k}={_quote(v)}" for k, v in getattr(record, "fields", {}).items()]
        if record.exc_info:
            parts.append(f"exc={_quote(self.formatException(record.exc_info))}")
        return " ".join(parts)


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is when a line is logged (tests swap it)."""

    def emit(self, record: logging.LogRecord) -> None:
        self.stream = sys.stderr
        super().emit(record)


def configure_logging(process: str, level: str = "info", path: str | None = None) -> logging.Logger:
    """Send the ``pps_bridge`` loggers' lines (``level`` and above) to ``path`` (appended) or stderr."""
    if level not in LOG_LEVELS:
        from pps_bridge.errors import bridge_error

        raise bridge_error("log-level", level, LOG_LEVELS)
    root = logging.getLogger("pps_bridge")
    for h in [h for h in root.handlers if getattr(h, _HANDLER_FLAG, False)]:
        root.removeHandler(h)
        h.close()
    handler: logging.Handler = logging.FileHandler(path) if path else _StderrHandler()
    setattr(handler, _HANDLER_FLAG, True)
    handler.setFormatter(KeyValueFormatter(process))
    root.addHandler(handler)
    root.setLevel(level.upper())
    return root


def log_event(logger: logging.Logger, level: int, event: str, **fields: Any) -> None:
    """One event with its fields (None values left out)."""
    if logger.isEnabledFor(level):
        logger.log(level, event, extra={"fields": {k: v for k, v in fields.items() if v is not None}})
