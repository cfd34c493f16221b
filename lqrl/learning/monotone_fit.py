"""Monotone policy improvement, the paper's eq. (12), as one QP per improvement.

``min_ϑ Σ_s (φ^T(x_s) ϑ_j - u_{s,j})²  s.t.  C ϑ <= 0`` for all inputs ``j`` at
once. The Hessian ``2 Φ^T Φ`` and the constraint matrix ``C`` depend only on the
state samples and ``δ_mon``, so they are built once, with one QP backend
(:mod:`lqrl.learning.qp_backends`: qpOASES through CasADi by default, DAQP, OSQP,
ProxQP or another CasADi plugin) that keeps its factorizations and warm-starts
from one improvement to the next; each improvement changes only the linear term.
A hand-written method of :mod:`lqrl.learning.active_set` stands in front of the
backend: the working-set method on large fits, the active-set shortcut in front
of the CasADi backends on small ones.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from lqrl._validation import as_matrix, fail
from lqrl.errors import InvalidParameterError
from lqrl.learning.active_set import ShortcutBackend, WorkingSetBackend
from lqrl.learning.basis import RBFGrid
from lqrl.learning.config import DEFAULT_QP_SOLVER  # the solver used unless another is asked for
from lqrl.learning.qp_backends import MonotoneQP, QPBackend, is_casadi_backend, make_backend
from lqrl.policies.constraints import (
    check_delta,
    check_periodic_monotonicity,
    monotonicity_constraints,
)

__all__ = ["DEFAULT_QP_SOLVER", "LARGE_FIT_SIZE", "MonotonePolicyFit", "QPStats"]

#: Fits with more parameters than this (``ninputs · N``) put the hand-written
#: working-set method (:class:`~lqrl.learning.active_set.WorkingSetBackend`) in front
#: of the QP backend when ``reuse_active_set`` is on: the QP re-solved on the previous
#: working set of difference constraints, then the plateau method from the previous
#: solution, the backend only if both fail. Below it (the DC motor's 81, the
#: two-inertia drive's 125) the CasADi backends get the active-set shortcut
#: (:class:`~lqrl.learning.active_set.ShortcutBackend`) and the native libraries
#: solve every QP alone, which is faster for them (``docs/performance.md``).
LARGE_FIT_SIZE = 400


@dataclass
class QPStats:
    """Solve times (ms) of every improvement QP, the number that failed, the
    number that succeeded only after a cold restart, and the number solved on
    the previous active set without calling the solver (``reused``)."""

    solve_ms: list[float] = field(default_factory=list)
    failures: int = 0
    cold_restarts: int = 0
    messages: list[str] = field(default_factory=list)
    reused: int = 0

    def summary(self) -> dict[str, float | int]:
        """``median_ms``, ``p99_ms``, ``max_ms``, ``failures``, ``cold_restarts``,
        ``reused``, ``count``."""
        t = np.asarray(self.solve_ms)
        counts = {"failures": self.failures, "cold_restarts": self.cold_restarts,
                  "reused": self.reused, "count": int(t.size)}
        if t.size == 0:   # None, not NaN: the summary goes into strict JSON files
            return {"median_ms": None, "p99_ms": None, "max_ms": None, **counts}
        return {"median_ms": float(np.median(t)), "p99_ms": float(np.percentile(t, 99)),
                "max_ms": float(t.max()), **counts}


class MonotonePolicyFit:
    """Least-squares fit of a monotone RBF policy to target actions (eq. 12).

    Parameters
    ----------
    grid : RBFGrid
        Policy basis functions.
    delta : array_like, shape (ninputs, D)
        Monotonicity directions per input (entries in {-1, 0, +1}).
    samples : array_like, shape (N_s, D)
        The state samples ``x_1, ..., x_{N_s}``; at least as many as RBFs.
    solver : str
        The QP backend (:mod:`lqrl.learning.qp_backends`): ``"qpoases"`` (CasADi,
        the paper's) by default, ``"daqp"``, ``"osqp"``, ``"proxsuite"`` or
        ``"casadi:<plugin>"``.
    solver_options : dict, optional
        The backend's settings, replacing lqrl's (for the CasADi backends the
        options of :func:`casadi.conic`).
    inside : ndarray of bool, shape ``grid.sizes``, optional
        Impose monotonicity only between neighbours whose centres are both
        inside (see :func:`lqrl.policies.monotonicity_constraints`). Along a
        periodic dimension of ``grid`` with a non-zero direction it must
        exclude the wrap (:func:`lqrl.policies.check_periodic_monotonicity`).
    reuse_active_set : bool
        Re-solve each QP on the previous active set first and call the backend
        only if it changed: on fits with more than :data:`LARGE_FIT_SIZE`
        parameters by the working-set method
        (:class:`~lqrl.learning.active_set.WorkingSetBackend`), on smaller ones by
        the active-set shortcut in front of a CasADi backend
        (:class:`~lqrl.learning.active_set.ShortcutBackend`; the native libraries
        are faster alone). False calls the backend every time.

    Raises
    ------
    InvalidParameterError
        Bad arguments, or an unknown backend name.
    DependencyError
        The backend's library is not installed.
    """

    def __init__(self, grid: RBFGrid, delta: np.ndarray, samples: np.ndarray,
                 solver: str = DEFAULT_QP_SOLVER,
                 solver_options: dict[str, Any] | None = None,
                 inside: np.ndarray | None = None, reuse_active_set: bool = True) -> None:
        if not isinstance(reuse_active_set, (bool, np.bool_)):
            raise fail("reuse_active_set", "True or False", reuse_active_set)
        self.grid = grid
        self.delta = check_delta(delta, grid.ndim)
        self.samples = as_matrix("samples", samples, (None, grid.ndim))
        if self.samples.shape[0] < grid.size:
            raise fail("samples", f"at least {grid.size} state samples (one per RBF)",
                       f"{self.samples.shape[0]} samples")
        self.solver = solver
        m = self.delta.shape[0]
        self.ninputs = m
        # (N_s, N), Fortran-ordered: phi @ theta.T (the Q-values at the samples) and
        # phi.T @ targets read it along columns
        self._phi = np.asfortranarray(grid(self.samples))
        gram = 2.0 * self._phi.T @ self._phi
        check_periodic_monotonicity(grid, self.delta, inside, "delta")
        self.constraints = monotonicity_constraints(grid.sizes, self.delta, inside)
        hessian = np.kron(np.eye(m), gram) if m > 1 else gram
        self.qp = MonotoneQP(hessian, sp.csr_matrix(self.constraints))
        backend: QPBackend = make_backend(solver, self.qp, solver_options)
        if reuse_active_set and m * grid.size > LARGE_FIT_SIZE and self.qp.nc:
            try:
                backend = WorkingSetBackend(self.qp, backend)
            except InvalidParameterError:    # rows not all differences (not eq. 12's)
                backend = ShortcutBackend(self.qp, backend)
        elif reuse_active_set and is_casadi_backend(solver):
            backend = ShortcutBackend(self.qp, backend)
        self.backend = backend
        self._needs_reset = False
        self.stats = QPStats()

    @property
    def phi(self) -> np.ndarray:
        """RBF values at the samples, shape (N_s, N)."""
        return self._phi

    def fit(self, targets: np.ndarray, previous: np.ndarray) -> tuple[np.ndarray, bool]:
        """Solve eq. (12) for ``targets`` (N_s, ninputs).

        The backend warm-starts from its previous solve (``previous`` is passed as
        the starting point to the backends that take one); large fits first try
        the previous working set (see ``reuse_active_set``). A failed solve is
        retried once from a cold start (:meth:`QPBackend.reset
        <lqrl.learning.qp_backends.QPBackend.reset>`); only a failed retry counts,
        and ``previous`` is then returned.

        Returns
        -------
        params : ndarray, shape (ninputs, N)
            The new parameters, or ``previous`` unchanged if the QP failed.
        ok : bool
            Whether the backend reported success. Failures are counted in
            :attr:`stats` and never raise.
        """
        n_s = self._phi.shape[0]
        if np.shape(targets) != (n_s, self.ninputs):
            raise InvalidParameterError(f"targets: expected shape ({n_s}, {self.ninputs}), got "
                                        f"shape {np.shape(targets)}")
        if np.shape(previous) != (self.ninputs, self.grid.size):
            raise InvalidParameterError(f"previous: expected shape ({self.ninputs}, "
                                        f"{self.grid.size}), got shape {np.shape(previous)}")
        if not (np.all(np.isfinite(targets)) and np.all(np.isfinite(previous))):
            raise InvalidParameterError("targets/previous: expected finite values, got NaN or inf")
        g = -2.0 * (self._phi.T @ targets).T.reshape(-1)
        x0 = np.asarray(previous, dtype=float).reshape(-1)
        t0 = time.perf_counter()
        if self._needs_reset:
            self.backend.reset()
            self._needs_reset = False
        sol = self.backend.solve(g, x0)
        if not sol.ok:                       # retry once from a cold start
            self.backend.reset()
            sol = self.backend.solve(g, x0)
            if sol.ok:
                self.stats.cold_restarts += 1
        self.stats.solve_ms.append((time.perf_counter() - t0) * 1e3)
        if sol.ok:
            self.stats.reused += int(sol.reused)
            return sol.x.reshape(self.ninputs, self.grid.size), True
        self._needs_reset = True
        self.stats.failures += 1
        if len(self.stats.messages) < 20:
            self.stats.messages.append(sol.message)
        return np.array(previous, dtype=float, copy=True), False
