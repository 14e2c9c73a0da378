"""Generated blocks in Markdown docs, so the figures a doc shows come from the command that prints them.

A block is the text between ``<!-- generated:NAME -->`` and ``<!-- /generated:NAME -->``; a report
command replaces it (atomically) with its output and the command line that produced it.
"""

from __future__ import annotations

from pathlib import Path

from swarm_env.files import atomic_write_text


def markers(name: str) -> tuple[str, str]:
    return f"<!-- generated:{name} -->", f"<!-- /generated:{name} -->"


def replace_block(path: Path, name: str, text: str) -> None:
    """Put ``text`` between the markers of block ``name`` in ``path``; a missing block raises naming it."""
    begin, end = markers(name)
    doc = path.read_text()
    start, stop = doc.find(begin), doc.find(end)
    if start < 0 or stop < start:
        raise ValueError(f"{path}: no generated block {name!r}; allowed: a file holding the lines {begin} and {end}")
    atomic_write_text(path, doc[: start + len(begin)] + "\n" + text.strip() + "\n" + doc[stop:])
