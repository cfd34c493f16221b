"""Size and memory of a learning run, reported and checked before it starts.

The dominant term is the dense ``n × n`` matrix ``Γ`` of LSTD-Q, with
``n = n_actions · Π N_d``, its LU copy, and above
:data:`~lqrl.learning.lstdq.ITERATIVE_SIZE` the kept ``Γ⁻¹`` and the
temporaries of its update (``3.125 n²`` doubles in all); the monotone
learner adds the ``N_s × N`` sample features and the QP's Hessian
``(m N)²``. A configuration whose estimate
exceeds the memory available (the host's, or a container's cgroup limit if
smaller) is refused with the estimate in the message.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lqrl.errors import InvalidParameterError
from lqrl.learning.lstdq import ITERATIVE_SIZE

__all__ = ["RunSize", "available_memory", "cgroup_memory_available", "check_fits",
           "estimate_run_size"]

_F8 = 8  # bytes per float64


@dataclass(frozen=True)
class RunSize:
    """Basis sizes and the estimated peak memory of one run.

    Attributes
    ----------
    n_state_rbfs : int
        ``N = Π N_d``.
    n_q_basis : int
        ``n = n_actions · N`` (Q-function basis functions).
    n_policy_params : int
        ``ninputs · N`` for the monotone learner, 0 for the original one.
    bytes : int
        Estimated peak memory of the learner's arrays.
    """

    n_state_rbfs: int
    n_q_basis: int
    n_policy_params: int
    bytes: int
    snapshot_bytes: int = 0

    def describe(self) -> str:
        """One line for a log or a terminal."""
        pol = f", {self.n_policy_params} policy parameters" if self.n_policy_params else ""
        return (f"{self.n_state_rbfs} state RBFs, {self.n_q_basis} Q-function basis "
                f"functions{pol}, about {self.bytes / 2**20:.1f} MiB")


def estimate_run_size(sizes: tuple[int, ...], n_actions: int, ninputs: int, n_samples: int,
                      n_snapshots: int, monotone: bool) -> RunSize:
    """Estimate the arrays of a run (see the module docstring for the terms)."""
    N = int(np.prod(sizes, dtype=np.int64))
    n = n_actions * N
    total = 2 * n * n * _F8                   # Γ and the LU copy made by the solve
    if n > ITERATIVE_SIZE:
        # the kept Γ⁻¹ (updated in place), and the Woodbury update's temporaries beyond
        # the LU copy's n²: at most n / 4 pending transitions, four k × n arrays and
        # two k × k ones, n² + n² / 8
        total += n * n * _F8 + n * n * _F8 // 8
    snapshots = n_snapshots * (ninputs if monotone else n_actions) * N * _F8
    total += snapshots
    p = 0
    if monotone:
        p = ninputs * N
        total += n_samples * N * _F8 * 2      # Φ at the samples and a temporary
        total += p * p * _F8 * 4              # the QP Hessian (numpy and CasADi copies), and
        #                                       the active-set shortcut's H^-1 and projector
        total += 2 * sum((s - 1) * N // s for s in sizes) * ninputs * 3 * _F8  # constraints
    return RunSize(N, n, p, int(total), int(snapshots))


def available_memory() -> int | None:
    """Bytes of memory available to this process, or None if unknown.

    The smaller of the host's (Linux ``MemAvailable``) and what the process's
    cgroup still allows (:func:`cgroup_memory_available`: a container's limit,
    v1 or v2), so that a run a container would OOM-kill is refused instead.
    """
    host = _meminfo_available()
    group = cgroup_memory_available()
    known = [v for v in (host, group) if v is not None]
    return min(known) if known else None


def _meminfo_available() -> int | None:
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


#: A cgroup v1 ``memory.limit_in_bytes`` at or above this means "no limit" (the kernel
#: writes the largest page-aligned ``LONG_MAX``).
_V1_UNLIMITED = 1 << 60


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError):
        return None
    if text == "max":
        return None
    try:
        return int(text)
    except ValueError:
        return None


def _group_dirs(mount: Path, group: str) -> list[Path]:
    """The cgroup folder of ``group`` under ``mount`` and its ancestors up to ``mount``
    (a limit may sit on any of them); ``mount`` alone when the group's folder is not
    visible (a container that mounts its own cgroup as the root)."""
    parts = [p for p in group.strip("/").split("/") if p]
    dirs = [mount.joinpath(*parts[:i]) for i in range(len(parts), 0, -1)]
    dirs = [d for d in dirs if d.is_dir()]
    return [*dirs, mount] if mount.is_dir() else dirs


def cgroup_memory_available(root: str | os.PathLike = "/sys/fs/cgroup",
                            proc_cgroup: str | os.PathLike = "/proc/self/cgroup") -> int | None:
    """Bytes the process's memory cgroup still allows (limit − usage), or None if no
    limit is set or no cgroup is found.

    cgroup v2 (``0::PATH`` in ``/proc/self/cgroup``): ``memory.max`` and
    ``memory.current`` under ``root/PATH``; cgroup v1 (``N:memory:PATH`` or a line
    whose controllers include ``memory``): ``memory.limit_in_bytes`` and
    ``memory.usage_in_bytes`` under ``root/memory/PATH``. The smallest headroom of
    the group and its ancestors counts.

    Parameters
    ----------
    root : path-like
        The cgroup file system's mount point.
    proc_cgroup : path-like
        The process's cgroup membership file.

    Returns
    -------
    int or None
    """
    try:
        lines = Path(proc_cgroup).read_text(encoding="utf-8").splitlines()
    except OSError:
        return None
    base = Path(root)
    headroom: list[int] = []
    for line in lines:
        fields = line.split(":", 2)
        if len(fields) != 3:
            continue
        _, controllers, group = fields
        if controllers == "":                               # v2, unified hierarchy
            mount = base if (base / "cgroup.controllers").exists() else base / "unified"
            files = ("memory.max", "memory.current", None)
        elif "memory" in controllers.split(","):          # v1 memory controller
            mount = base / "memory"
            if not mount.is_dir():
                mount = base / controllers
            files = ("memory.limit_in_bytes", "memory.usage_in_bytes", _V1_UNLIMITED)
        else:
            continue
        limit_name, usage_name, unlimited = files
        for folder in _group_dirs(mount, group):
            limit = _read_int(folder / limit_name)
            if limit is None or (unlimited is not None and limit >= unlimited):
                continue
            usage = _read_int(folder / usage_name) or 0
            headroom.append(max(0, limit - usage))
    return min(headroom) if headroom else None


def check_fits(size: RunSize, sizes: tuple[int, ...], limit: int | None = None,
               duration: float | None = None) -> None:
    """Refuse a run whose estimate exceeds ``limit`` (default: the memory available).

    The message blames ``duration`` when the snapshots dominate, the grid otherwise.
    """
    limit = available_memory() if limit is None else limit
    if limit is not None and size.bytes > limit:
        if duration is not None and size.snapshot_bytes > size.bytes / 2:
            raise InvalidParameterError(
                f"duration: expected a run whose policy snapshots fit in memory (estimate "
                f"{size.bytes / 2**30:.2f} GiB > {limit / 2**30:.2f} GiB available), got "
                f"{duration:g} s")
        raise InvalidParameterError(
            f"config.sizes: expected a grid whose run fits in memory (estimate "
            f"{size.bytes / 2**30:.2f} GiB for {size.n_q_basis} basis functions > "
            f"{limit / 2**30:.2f} GiB available), got sizes {tuple(sizes)}")
