"""Import pybullet without its console line.

pybullet's C extension prints "pybullet build time: <date>" to the process's stdout when it is first
imported; it lands in the middle of progress bars and command output. Python-level redirection
cannot catch it (it is written to file descriptor 1 by C), so the import runs with descriptors 1
and 2 pointed at the null device. Every module that needs pybullet imports it through here.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from types import ModuleType


@contextlib.contextmanager
def silenced_fds(*fds: int) -> Iterator[None]:
    """Point the given file descriptors at the null device for the block, then restore them (a
    descriptor that cannot be duplicated, e.g. closed, is left alone)."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved: list[tuple[int, int]] = []
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            try:
                saved.append((fd, os.dup(fd)))
            except OSError:
                continue
            os.dup2(null, fd)
        yield
    finally:
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
        os.close(null)


def import_pybullet() -> ModuleType:
    """The ``pybullet`` module, imported (the first time) with stdout and stderr silenced."""
    module = sys.modules.get("pybullet")
    if module is not None:
        return module
    with silenced_fds(1, 2):
        import pybullet
    return pybullet
