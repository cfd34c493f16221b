"""Reading ``.npz`` archives (policies, checkpoints) with errors that name the file."""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from lqrl.errors import ResultsError

__all__ = ["read_npz"]


def read_npz(path: Any, name: str, kind: str) -> dict[str, np.ndarray]:
    """All arrays of the ``.npz`` file ``path`` (no pickles).

    A missing, empty, truncated or otherwise unreadable file raises
    :class:`~lqrl.errors.ResultsError` naming the parameter ``name`` and the
    ``kind`` of file expected.
    """
    p = Path(path)
    if not p.is_file():
        raise ResultsError(f"{name}: expected an existing {kind} file, got {str(p)!r}")
    try:
        with np.load(p, allow_pickle=False) as f:
            return {k: f[k] for k in f.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise ResultsError(f"{name}: expected a {kind} file, got {str(p)!r}, which is not a "
                           "readable .npz archive (empty, truncated or another format)") from exc
