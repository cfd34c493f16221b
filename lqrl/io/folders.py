"""Output folders: lqrl writes only into a folder that is new, empty, or its own.

A folder is lqrl's own when it holds the record a command leaves there (a
``run.json`` of ``lqrl train``, a ``config.json`` of ``lqrl reproduce``, ...):
files with lqrl's names in a folder without such a record are the user's, and
are never overwritten. An empty ``--out`` is refused too: it would mean the
current folder.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from lqrl._validation import fail
from lqrl.errors import InvalidParameterError

__all__ = ["check_output_folder", "check_output_name"]


def check_output_name(value: Any, option: str = "out") -> Path:
    """``value`` as a path, refusing an empty one (``""`` would be the current folder).

    Raises
    ------
    InvalidParameterError
        Naming ``option``.
    """
    if not isinstance(value, (str, os.PathLike)) or not str(os.fspath(value)).strip():
        raise fail(option, "a folder or file name (an empty one would be the current folder)",
                   value)
    return Path(value).expanduser()


def check_output_folder(value: Any, records: Sequence[str], *, option: str = "out",
                        what: str = "lqrl") -> Path:
    """The output folder ``value`` if lqrl may write into it, else an error.

    Accepted: a folder that does not exist yet, an empty one (hidden files
    aside), or one holding one of ``records`` (the record a previous run of the
    same command left there).

    Parameters
    ----------
    value : path-like
    records : sequence of str
        File names that mark the folder as a previous output of the command.
    option : str
        The option named in the error.
    what : str
        What the records are, for the message (e.g. ``"lqrl train run"``).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    InvalidParameterError
        Empty ``value``, a file, or a folder of someone else's files.
    """
    folder = check_output_name(value, option)
    if not folder.exists():
        return folder
    if not folder.is_dir():
        raise fail(option, "a folder", f"{str(value)!r} (a file)")
    visible = sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))
    if visible and not any((folder / name).exists() for name in records):
        shown = ", ".join(visible[:3]) + (", ..." if len(visible) > 3 else "")
        raise InvalidParameterError(
            f"{option}: expected a new or empty folder, or the output of a previous {what} "
            f"(holding {' or '.join(records)}), got {str(value)!r} holding other files "
            f"({shown}); choose another --{option}")
    return folder
