"""Size and memory of a learning run, reported and checked before it starts.

The dominant term is the dense ``n × n`` matrix ``Γ`` of LSTD-Q, with
``n = n_actions · Π N_d``, its LU copy, and above
:data:`~lqrl.learning.lstdq.ITERATIVE_SIZE` the kept ``Γ⁻¹`` and the
temporaries of its update (``3.125 n²`` doubles in all); the monotone
learner adds the ``N_s × N`` sample features and the QP's Hessian
``(m N)²``. A configuration whose estimate
exceeds the memory available is refused with the estimate in the message.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from lqrl.errors import InvalidParameterError
from lqrl.learning.lstdq import ITERATIVE_SIZE

__all__ = ["RunSize", "available_memory", "check_fits", "estimate_run_size"]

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
    """Bytes of memory available to this process (Linux ``MemAvailable``), or None."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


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
