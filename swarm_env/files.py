"""Atomic file writes that honour the user's umask: a temporary file beside the target, then a rename.

``tempfile.mkstemp`` creates its file 0600 whatever the umask (it is made for secrets), so results
written through it were unreadable to the group and others even where a plain ``open()`` gives
0644. Here the temporary file is created with ``os.open(..., 0o666)``, so the kernel applies the
umask exactly as it does for ``open()``; a target that already exists keeps its mode, as it would
under ``open(path, "w")``. Readers never see a half-written file: it appears whole or not at all.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text"]

_CREATE_MODE = 0o666  # what open() asks for; the umask takes its bits away


def _create_temp(path: Path, suffix: str) -> Path:
    """Create an empty, unique temporary file beside ``path`` (mode 0666 & ~umask) and return its path."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}{suffix or '.tmp'}")
        try:
            os.close(os.open(tmp, flags, _CREATE_MODE))
        except FileExistsError:
            continue
        return tmp
    raise FileExistsError(f"no free temporary name beside {path}")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path`` for a writer that needs a file name; rename it over ``path``.

    For writers that open the file themselves (a model's ``save``, Pillow, ffmpeg). ``suffix`` is the
    temporary name's ending, for writers that choose the format by it (``.zip``, ``.gif``). If the
    block raises, the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _create_temp(path, suffix)
    try:
        yield tmp
        with contextlib.suppress(FileNotFoundError):
            os.chmod(tmp, stat.S_IMODE(os.stat(path).st_mode))  # an existing file keeps its mode
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (flushed to disk before the rename); return the path."""
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    return path


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> Path:
    """`atomic_write_bytes` of ``text`` encoded with ``encoding``."""
    return atomic_write_bytes(path, text.encode(encoding))
