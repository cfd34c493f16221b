"""Monotone policy improvement, the paper's eq. (12), as one CasADi QP.

``min_ϑ Σ_s (φ^T(x_s) ϑ_j - u_{s,j})²  s.t.  C ϑ <= 0`` for all inputs ``j`` at
once. The Hessian ``2 Φ^T Φ`` and the constraint matrix ``C`` depend only on the
state samples and ``δ_mon``, so they are built once; each improvement changes
only the linear term. The CasADi ``conic`` object is created once per fit object
and called again for each improvement, which lets qpOASES hot-start from the
previous active set. Before calling it, the QP is re-solved on the previous
solution's active set and that candidate kept if it passes the optimality
conditions (:mod:`lqrl.learning.active_set`); the solver is called only when the active
set changed.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import casadi
import numpy as np
import scipy.sparse as sp

from lqrl._validation import as_matrix, fail
from lqrl.errors import InvalidParameterError, SolverError
from lqrl.learning.active_set import ActiveSetShortcut, DifferenceActiveSet, PlateauActiveSet
from lqrl.learning.basis import RBFGrid
from lqrl.learning.config import DEFAULT_QP_SOLVER  # the solver used unless another is asked for
from lqrl.policies.constraints import (
    check_delta,
    check_periodic_monotonicity,
    monotonicity_constraints,
)

__all__ = ["DEFAULT_QP_SOLVER", "LARGE_FIT_SIZE", "MonotonePolicyFit", "QPStats"]

#: Fits with more parameters than this (``ninputs · N``) use the large-fit path: the QP
#: re-solved on a working set of difference constraints tolerant of plateaus
#: (:class:`~lqrl.learning.active_set.DifferenceActiveSet`), the working set found when it
#: changed by a primal active-set method on plateaus started from the previous solution
#: (:class:`~lqrl.learning.active_set.PlateauActiveSet`; its rounded flow certificate
#: refined by a second flow when the working set's check needs it), then by a
#: warm-started QP solve (OSQP with the default solver, else the configured one), the
#: configured solver only if both fail.
#: Every accepted solution passes the QP's KKT conditions to ``rtol = 1e-9``. Below it
#: (the DC motor's 81, the two-inertia drive's 125) nothing changes.
LARGE_FIT_SIZE = 400

#: OSQP settings of the large-fit path: it only has to find the active set (the rows
#: within ``_ACTIVE_ATOL`` of zero, relative to ``max|ϑ|``) and multipliers close enough
#: to be corrected to an exact certificate.
_FINDER_OPTIONS: dict[str, Any] = {
    "osqp": {"verbose": False, "eps_abs": 1e-8, "eps_rel": 1e-8, "max_iter": 20000,
             "polish": False},
    "error_on_fail": False}
_ACTIVE_ATOL = 1e-6


_DEFAULT_OPTIONS: dict[str, dict[str, Any]] = {
    # measured on 600-s runs (docs/performance.md): no iterative refinement and no
    # nonzero-curvature tests (H is positive definite) give a median per-run p99 of
    # 4.5 instead of 5.3 ms on the DC motor, solutions within 1.1e-10 of qpOASES'
    # defaults. Dense, not sparse: sparse mode has a lower p99 on the DC motor (4.3 ms)
    # but is much slower with regional monotonicity (p99 8.0 against 1.6 ms) and on
    # large 4-D grids
    "qpoases": {"printLevel": "none", "numRefinementSteps": 0, "enableNZCTests": False},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000}},
    "proxqp": {"proxqp": {"eps_abs": 1e-9}},
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False},
    "highs": {"highs": {"output_flag": False}},
    "daqp": {},
    "hpipm": {"hpipm": {"warm_start": True}},
}


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence C-level stdout (qpOASES prints a licence banner once per instance)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):   # e.g. Jupyter: Python-level redirect
        with contextlib.redirect_stdout(io.StringIO()):
            yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _to_dm(matrix: sp.spmatrix) -> casadi.DM:
    csc = sp.csc_matrix(matrix)
    csc.sort_indices()
    sparsity = casadi.Sparsity(csc.shape[0], csc.shape[1], csc.indptr.tolist(),
                               csc.indices.tolist())
    return casadi.DM(sparsity, csc.data.tolist())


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
        CasADi conic plugin (``"qpoases"`` by default; e.g. ``"osqp"``,
        ``"proxqp"``, ``"qrqp"``).
    solver_options : dict, optional
        Options passed to :func:`casadi.conic`, replacing lqrl's defaults.
    inside : ndarray of bool, shape ``grid.sizes``, optional
        Impose monotonicity only between neighbours whose centres are both
        inside (see :func:`lqrl.policies.monotonicity_constraints`). Along a
        periodic dimension of ``grid`` with a non-zero direction it must
        exclude the wrap (:func:`lqrl.policies.check_periodic_monotonicity`).
    reuse_active_set : bool
        Re-solve each QP on the previous solution's active set first and call
        the solver only if that candidate is not optimal (see
        :mod:`lqrl.learning.active_set`); False calls the solver every time.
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
        if not isinstance(solver, str) or not casadi.has_conic(solver):
            raise fail("solver", "the name of an installed CasADi conic plugin (e.g. 'qpoases')",
                       solver)
        self.solver = solver
        m = self.delta.shape[0]
        self.ninputs = m
        # (N_s, N), Fortran-ordered: phi @ theta.T (the Q-values at the samples) and
        # phi.T @ targets read it along columns
        self._phi = np.asfortranarray(grid(self.samples))
        gram = 2.0 * self._phi.T @ self._phi
        hessian = sp.kron(sp.identity(m), sp.csr_matrix(gram))
        self._h = _to_dm(hessian)
        check_periodic_monotonicity(grid, self.delta, inside, "delta")
        self.constraints = monotonicity_constraints(grid.sizes, self.delta, inside)
        self._large = None
        if reuse_active_set and m * grid.size > LARGE_FIT_SIZE and self.constraints.shape[0]:
            finder, finder_options = _finder_solver(solver, solver_options)
            try:
                self._large = _LargeFit(hessian.toarray(), self.constraints, self._h,
                                        finder, finder_options)
            except InvalidParameterError:    # rows not all differences (not eq. 12's)
                self._large = None
        self._shortcut = ActiveSetShortcut(hessian.toarray(), self.constraints) if (
            reuse_active_set and self._large is None) else None
        self._a = _to_dm(self.constraints) if self.constraints.shape[0] else casadi.DM(
            0, m * grid.size)
        opts = dict(_DEFAULT_OPTIONS.get(solver, {}) if solver_options is None else solver_options)
        opts.setdefault("error_on_fail", False)
        self._options = opts
        self.stats = QPStats()
        self._build()

    def _build(self) -> None:
        """Create the conic (a fresh instance starts cold: no active set to hot-start from)."""
        try:
            with _quiet_stdout():
                self._conic = casadi.conic("monotone_fit", self.solver,
                                           {"h": self._h.sparsity(), "a": self._a.sparsity()},
                                           self._options)
        except RuntimeError as exc:
            raise SolverError(
                f"solver: could not build the CasADi conic {self.solver!r}: {exc}") from exc
        self._first_call = True
        self._needs_rebuild = False

    def _solve(self, g: np.ndarray, x0: np.ndarray) -> tuple[np.ndarray | None, str]:
        """One conic call: the solution (None on failure) and the solver's status.

        A solution's active set is remembered for the next call's shortcut."""
        args = {"h": self._h, "g": g, "a": self._a, "lba": -np.inf, "uba": 0.0, "x0": x0}
        try:
            if self._first_call:
                with _quiet_stdout():   # qpOASES prints its banner on the first solve
                    res = self._conic(**args)
                self._first_call = False
            else:
                res = self._conic(**args)
        except RuntimeError as exc:  # a solver that throws counts as a failure too
            return None, str(exc).splitlines()[0] if str(exc) else "error"
        stats = self._conic.stats()
        message = str(stats.get("return_status", ""))
        if not stats.get("success", False):
            return None, message
        x = np.asarray(res["x"], dtype=float)
        if not np.all(np.isfinite(x)):
            return None, "non-finite solution"
        if self._shortcut is not None:
            self._shortcut.remember(np.asarray(res["lam_a"], dtype=float))
        if self._large is not None:
            self._large.remember(x.reshape(-1), np.asarray(res["lam_a"], dtype=float))
        return x.reshape(-1), message

    @property
    def phi(self) -> np.ndarray:
        """RBF values at the samples, shape (N_s, N)."""
        return self._phi

    def fit(self, targets: np.ndarray, previous: np.ndarray) -> tuple[np.ndarray, bool]:
        """Solve eq. (12) for ``targets`` (N_s, ninputs).

        The QP is first re-solved on the active set of the previous solution
        and that candidate returned if it is optimal (unless the fit was made
        with ``reuse_active_set=False``). Otherwise the solver is called:
        qpOASES hot-starts from the active set of the previous call on the same
        instance; ``previous`` is passed as the initial guess ``x0`` (used by
        plugins that read it, e.g. OSQP) and returned if the QP fails. A failed
        solve is retried once on a fresh, cold instance, because qpOASES cannot
        hot-start from a QP it did not solve; only a failed retry counts.

        Returns
        -------
        params : ndarray, shape (ninputs, N)
            The new parameters, or ``previous`` unchanged if the QP failed.
        ok : bool
            Whether the solver reported success. Failures are counted in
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
        if self._shortcut is not None:
            x = self._shortcut.solve(g)
            if x is not None:
                self.stats.reused += 1
                self.stats.solve_ms.append((time.perf_counter() - t0) * 1e3)
                return x.reshape(self.ninputs, self.grid.size), True
        if self._large is not None:
            try:
                x = self._large.solve(g, x0)
            except (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError):
                x = None                     # the configured solver below decides
            if x is not None:
                self.stats.reused += int(self._large.last_reused)
                self.stats.solve_ms.append((time.perf_counter() - t0) * 1e3)
                return x.reshape(self.ninputs, self.grid.size), True
        if self._needs_rebuild:
            self._build()
        x, message = self._solve(g, x0)
        if x is None:                      # retry once from a cold start
            self._build()
            x, message = self._solve(g, x0)
            if x is not None:
                self.stats.cold_restarts += 1
        self.stats.solve_ms.append((time.perf_counter() - t0) * 1e3)
        if x is not None:
            return x.reshape(self.ninputs, self.grid.size), True
        self._needs_rebuild = True
        if self._shortcut is not None:
            self._shortcut.forget()
        if self._large is not None:
            self._large.forget()
        self.stats.failures += 1
        if len(self.stats.messages) < 20:
            self.stats.messages.append(message)
        return np.array(previous, dtype=float, copy=True), False


def _finder_solver(solver: str, options: dict[str, Any] | None) -> tuple[str, dict[str, Any]]:
    """The QP plugin (and its options) the large-fit path calls to find a working set.

    With the default solver, OSQP when CasADi has it (warm-started, loose tolerances:
    it only has to find the active set; dense qpOASES is slow at this size); with any
    other solver, that solver with its options (a user who picked one gets only it)."""
    if solver == DEFAULT_QP_SOLVER and options is None and casadi.has_conic("osqp"):
        return "osqp", _FINDER_OPTIONS
    opts = dict(_DEFAULT_OPTIONS.get(solver, {}) if options is None else options)
    opts.setdefault("error_on_fail", False)
    return solver, opts


class _LargeFit:
    """The large-fit path (see :data:`LARGE_FIT_SIZE`): working-set re-solve, then the
    plateau finder (its factorized plateaus passed both ways), then a warm-started solve
    of ``solver`` (:func:`_finder_solver`) to find a new working set, each result
    KKT-verified. A solver that cannot be built or throws gives None (no working set)."""

    def __init__(self, hessian: np.ndarray, constraints: sp.spmatrix, h_dm: casadi.DM,
                 solver: str = "osqp", options: dict[str, Any] | None = None) -> None:
        self.working = DifferenceActiveSet(hessian, constraints)
        self.finder = PlateauActiveSet(hessian, constraints)
        self.finder_solves = 0      # QPs solved by the plateau finder (no QP-solver call)
        self._solver = solver
        self._options = _FINDER_OPTIONS if options is None else options
        self._h = h_dm
        self._a = _to_dm(constraints)
        self._lam = np.zeros(constraints.shape[0])
        self.last_reused = False
        self._conic: casadi.Function | None = None

    def remember(self, x: np.ndarray, lam: np.ndarray) -> None:
        """Working set and certificate from an exact solver's solution."""
        self._lam = lam.reshape(-1)
        self.working.remember(x, self._lam, _ACTIVE_ATOL * max(1.0, float(np.abs(x).max())))

    def forget(self) -> None:
        self.working.forget()

    def solve(self, g: np.ndarray, x0: np.ndarray) -> np.ndarray | None:
        """The verified optimum, or None (then the configured solver is needed)."""
        x = self.working.solve(g)
        if x is not None:
            self.last_reused = True
            return x
        self.last_reused = False
        found = self.finder.solve(g, x0, _ACTIVE_ATOL * max(1.0, float(np.abs(x0).max())),
                                  self.working.partition)
        if found is not None:
            xf, lam = found
            self.working.remember(xf, lam, _ACTIVE_ATOL * max(1.0, float(np.abs(xf).max())),
                                  self.finder.partition)
            x = self.working.solve(g)
            if x is None and self.working.active is not None:
                # the flow's rounding left a correction of a zero multiplier negative:
                # a second flow on the remaining residual makes the certificate exact
                lam = self.finder.refine(xf, g, lam, self.working.active)
                if lam is not None:
                    self.working.remember(
                        xf, lam, _ACTIVE_ATOL * max(1.0, float(np.abs(xf).max())),
                        self.working.partition or self.finder.partition)
                    x = self.working.solve(g)
            if x is not None:
                self.finder_solves += 1
                return x
        try:
            if self._conic is None:
                with _quiet_stdout():
                    self._conic = casadi.conic(
                        "monotone_fit_finder", self._solver,
                        {"h": self._h.sparsity(), "a": self._a.sparsity()}, self._options)
            res = self._conic(h=self._h, g=g, a=self._a, lba=-np.inf, uba=0.0, x0=x0,
                              lam_a0=self._lam)
        except RuntimeError:
            return None
        xo = np.asarray(res["x"], dtype=float).reshape(-1)
        lam = np.asarray(res["lam_a"], dtype=float).reshape(-1)
        if not (np.all(np.isfinite(xo)) and np.all(np.isfinite(lam))):
            return None
        self.working.remember(xo, lam, _ACTIVE_ATOL * max(1.0, float(np.abs(xo).max())))
        x = self.working.solve(g)
        if x is not None:
            self._lam = lam
        return x
