"""Atomic file writes: a reader sees the old file or the whole new one, never half.

Every file lqrl writes goes through :func:`atomic_write_bytes` (or
:func:`atomic_write` for writers that need a file name): the data is written to
a hidden temporary file made by :func:`tempfile.mkstemp` in the target's folder
(unique per call, so threads and processes writing the same target never share
one; in the same folder because :func:`os.replace` must not cross file
systems), flushed to disk, renamed over the target, and the folder is flushed
so that the rename survives a power cut. A failure (a full disk, an interrupt)
removes the temporary file and leaves any previous file untouched. The new file
gets the permissions of the file it replaces, else the usual ones (``0o666``
less the umask), not :func:`tempfile.mkstemp`'s private ``0o600``.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text", "fsync_folder",
           "temporary_name", "temporary_pid"]

#: Separates the writer's process id from mkstemp's random part in a temporary name.
_MARK = "~"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_DEFAULT_MODE = 0o666 & ~_umask()


def temporary_name(path: Path) -> Path:
    """A new hidden temporary file beside ``path``: ``.NAME.PID~RANDOM.tmp``, created empty.

    Unique per call (:func:`tempfile.mkstemp`); the process id lets
    :func:`temporary_pid` tell a killed writer's leftover from a write in progress.
    """
    path = Path(path)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}{_MARK}", suffix=".tmp",
                                dir=path.parent)
    os.close(fd)
    return Path(name)


def temporary_pid(path: Path) -> int | None:
    """The writer's process id in a temporary file name of :func:`temporary_name`
    (or of the older ``.NAME.PID.tmp`` form), else None."""
    name = Path(path).name
    if not (name.startswith(".") and name.endswith(".tmp")):
        return None
    pid = name[:-len(".tmp")].rpartition(".")[2].partition(_MARK)[0]
    return int(pid) if pid.isdigit() else None


def fsync_folder(folder: str | os.PathLike) -> None:
    """Flush a folder's entries (a rename into it) to disk, where the system allows it."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None]) -> Path:
    """Create ``path`` atomically with ``write(tmp)``, which writes the file ``tmp``.

    For writers that insist on a file name of their own (matplotlib's
    ``savefig``, an archive builder, ``casadi.Function.save``);
    :func:`atomic_write_bytes` otherwise. ``tmp`` exists (empty) when ``write``
    is called; ``write`` may replace it.
    """
    target = Path(path)
    tmp = temporary_name(target)
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        try:
            mode = os.stat(target).st_mode & 0o7777
        except OSError:
            mode = _DEFAULT_MODE
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_folder(target.parent)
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
