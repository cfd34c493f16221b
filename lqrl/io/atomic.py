"""Atomic file writes: a reader sees the old file or the whole new one, never half.

Every file lqrl writes goes through :func:`atomic_write_bytes`: the data is
written to a hidden temporary file in the same directory (``os.replace``
must not cross file systems), flushed to disk, then renamed over the target.
A failure (a full disk, an interrupt) removes the temporary file and leaves
any previous file untouched.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text", "temporary_name"]


def temporary_name(path: Path) -> Path:
    """The temporary file :func:`atomic_write` uses for ``path`` (hidden, per process)."""
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None]) -> Path:
    """Create ``path`` atomically with ``write(tmp)``, which writes the file ``tmp``.

    For writers that insist on a file name of their own (matplotlib's
    ``savefig``, an archive builder); :func:`atomic_write_bytes` otherwise.
    """
    target = Path(path)
    tmp = temporary_name(target)
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return target


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            f.write(data)

    return atomic_write(path, write)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))
