"""Sending an FMU to the workers of a cluster, content-addressed by its SHA-256.

A plant spec ``fmu:PATH?...`` names a file on the machine that starts a
reproduction. A Dask worker on another machine has no such file, so
:func:`fmu_payload` reads it once (its bytes and their SHA-256), the runner
sends the payload to every worker once (:meth:`distributed.Client.scatter`),
and each run calls :func:`materialise` on its worker: the bytes are checked
against the hash on arrival and written once per worker to
``<cache>/<sha256>/<file name>`` (the worker's local directory, else the
system's temporary folder), and the run builds its plant from the spec with
that path. A file already there is used only if its own hash matches, so a
cache shared by several workers or left from an earlier reproduction is safe.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from lqrl.errors import ClusterError
from lqrl.plants.spec import parse_fmu_spec

__all__ = ["FMUPayload", "fmu_payload", "materialise"]

#: Folder name of the content-addressed FMU cache.
CACHE_NAME = "lqrl-fmu-cache"


@dataclass(frozen=True)
class FMUPayload:
    """An FMU file in transit: its name, its bytes and their SHA-256 (hex)."""

    name: str
    sha256: str
    data: bytes


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def fmu_payload(spec: str) -> FMUPayload | None:
    """The payload of the FMU a spec names (None for a spec that is not ``fmu:``)."""
    if not spec.startswith("fmu:"):
        return None
    path = Path(parse_fmu_spec(spec)[0]).expanduser()
    data = path.read_bytes()
    return FMUPayload(path.name, _digest(data), data)


def _cache_root() -> Path:
    try:
        from distributed import get_worker

        return Path(get_worker().local_directory) / CACHE_NAME
    except (ImportError, ValueError):      # not on a Dask worker
        return Path(tempfile.gettempdir()) / CACHE_NAME


def materialise(spec: str, payload: FMUPayload, root: Path | None = None) -> str:
    """``spec`` with its FMU path replaced by this machine's copy of ``payload``.

    Raises
    ------
    ClusterError
        The bytes that arrived do not have the SHA-256 they were sent with.
    """
    if _digest(payload.data) != payload.sha256:
        raise ClusterError(f"plant: expected the FMU {payload.name!r} with SHA-256 "
                           f"{payload.sha256}, got bytes with SHA-256 {_digest(payload.data)} "
                           "on this worker (corrupted in transit)")
    folder = (root or _cache_root()) / payload.sha256
    target = folder / payload.name
    if not (target.is_file() and _digest(target.read_bytes()) == payload.sha256):
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".part-")
        try:
            with os.fdopen(fd, "wb") as handle:
                handle.write(payload.data)
            os.replace(tmp, target)         # whole file or none, for concurrent runs
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    path, _ = parse_fmu_spec(spec)
    return f"fmu:{target}{spec[4 + len(path):]}"
