"""Where numba keeps lqrl's compiled functions: one folder per state of lqrl's sources.

Importing this module sets it (:func:`configure`); the modules with compiled
functions import it before numba.

numba caches a compiled function beside its own source file's time stamp, and
checks only that stamp: a function that calls compiled functions of another
module keeps its cached machine code when that module changes, and runs the
old callee. lqrl's kernels call across modules (the learning loop steps an
FMU through :mod:`lqrl.plants.fmu_compiled`), so the cache lives in a folder
named after the stamps of all of lqrl's modules: any change to lqrl (an
upgrade, an edit of a checkout) starts a new cache, compiled once. Folders of
other states that have not been used for a week are removed.

The cache is under ``platformdirs.user_cache_dir("lqrl")`` (``~/.cache/lqrl``
on Linux), never inside the installed package; setting ``NUMBA_CACHE_DIR``
before lqrl is imported puts it elsewhere (and then as it is).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
from pathlib import Path

__all__ = ["cache_dir", "configure"]

#: Cache folders of other source states unused for this long are removed (seconds).
STALE_AFTER_S = 7 * 24 * 3600


def cache_dir(package: Path | None = None) -> Path:
    """The cache folder of the sources of ``package`` (default: lqrl's) as they are now."""
    import platformdirs

    package = Path(__file__).resolve().parent if package is None else package
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        stat = path.stat()
        digest.update(f"{path.relative_to(package)}:{stat.st_mtime_ns}:{stat.st_size};"
                      .encode())
    return Path(platformdirs.user_cache_dir("lqrl")) / "numba" / digest.hexdigest()[:16]


def _prune(folder: Path) -> None:
    """Remove the sibling folders of ``folder`` unused for :data:`STALE_AFTER_S`."""
    now = time.time()
    try:
        siblings = [p for p in folder.parent.iterdir() if p.is_dir() and p != folder]
    except OSError:
        return
    for sibling in siblings:
        try:
            if now - sibling.stat().st_mtime > STALE_AFTER_S:
                shutil.rmtree(sibling, ignore_errors=True)
        except OSError:
            pass


def configure() -> None:
    """Point numba's cache at :func:`cache_dir` unless ``NUMBA_CACHE_DIR`` is set; call
    before numba is imported (numba reads the variable then)."""
    if "NUMBA_CACHE_DIR" in os.environ:
        return
    folder = cache_dir()
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        os.utime(folder)                 # in use: keeps it from being pruned
    except OSError:
        return
    _prune(folder)


configure()
