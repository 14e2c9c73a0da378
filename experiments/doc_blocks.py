"""Generated blocks in Markdown docs, so the figures a doc shows come from the command that prints them.

A block is the text between ``<!-- generated:NAME -->`` and ``<!-- /generated:NAME -->``; a report
command replaces it (atomically) with its output and the command line that produced it.
"""

from __future__ import annotations

from pathlib import Path

from swarm_env.files import atomic_write_text


def markers(name: str) -> tuple[str, str]:
    return f"<!-- generated:{name} -->", f"<!-- /generated:{name} -->"


def check_block(path: Path, name: str) -> str:
    """The text of ``path`` if it holds block ``name``; else a ValueError naming the file and the block
    (so that a report command can refuse a bad ``--doc`` before it runs)."""
    begin, end = markers(name)
    try:
        doc = Path(path).read_text()
    except OSError as exc:
        raise ValueError(f"--doc {path}: cannot read it ({exc.strerror}); allowed: an existing Markdown file "
                         f"holding the lines {begin} and {end}") from None
    start, stop = doc.find(begin), doc.find(end)
    if start < 0 or stop < start:
        raise ValueError(f"--doc {path}: no generated block {name!r}; allowed: a file holding the lines {begin} "
                         f"and {end}")
    return doc


def replace_block(path: Path, name: str, text: str) -> None:
    """Put ``text`` between the markers of block ``name`` in ``path``; a missing file or block raises
    naming it (`check_block`)."""
    begin, end = markers(name)
    doc = check_block(path, name)
    start, stop = doc.find(begin), doc.find(end)
    atomic_write_text(path, doc[: start + len(begin)] + "\n" + text.strip() + "\n" + doc[stop:])
