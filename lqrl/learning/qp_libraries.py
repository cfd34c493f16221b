"""QP libraries behind :class:`~lqrl.learning.qp_backends.QPBackend`, each through its
own Python API: DAQP, OSQP and ProxQP (proxsuite).

Each is set up once with ``H`` and ``C`` and given only the new linear term per QP.
Their settings are the tight ones of the comparison in ``docs/performance.md``
(a solution must violate no constraint by more than 1e-9 of ``max(1, max|ϑ|)``);
``options`` replace them key by key. A solution that the library does not
report as solved, or that is not finite and feasible, is a failure.
"""

from __future__ import annotations

import importlib
from typing import Any, ClassVar

import numpy as np
import scipy.sparse as sp

from lqrl._validation import fail
from lqrl.errors import SolverError
from lqrl.learning.qp_backends import MonotoneQP, QPSolution, quiet_stdout

__all__ = ["DAQP_OPTIONS", "OSQP_OPTIONS", "PROXQP_OPTIONS", "DAQPBackend", "OSQPBackend",
           "ProxQPBackend"]

#: DAQP's settings: its defaults. Its working-set constraints hold to rounding, and the
#: feasibility check every solution passes (1e-9) refuses the rest; a tighter
#: ``primal_tol`` (1e-9) made the cart-pole's QPs about 5 times slower with the same
#: solutions.
DAQP_OPTIONS: dict[str, Any] = {}

#: OSQP's settings: tolerances 1e-9, polishing on (the active set's KKT system solved
#: at the end), warm starts from the previous solution.
OSQP_OPTIONS: dict[str, Any] = {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True,
                                "polish_refine_iter": 10, "warm_starting": True,
                                "max_iter": 100_000, "verbose": False}

#: ProxQP's settings: absolute tolerance 1e-9 and no relative one; infeasibility
#: tolerances 1e-12 (at its default 1e-4 it calls feasible QPs infeasible).
PROXQP_OPTIONS: dict[str, Any] = {"eps_abs": 1e-9, "eps_rel": 0.0, "eps_primal_inf": 1e-12,
                                  "eps_dual_inf": 1e-12, "max_iter": 100_000,
                                  "verbose": False}

_INF = 1e30          # DAQP's infinity; ProxQP takes it as "no bound" too


def _finish(qp: MonotoneQP, x: Any, lam: Any, message: str) -> QPSolution:
    """A solution checked for finiteness and feasibility."""
    x = np.array(x, dtype=float).reshape(-1)
    if x.size != qp.n or not qp.feasible(x):
        return QPSolution(None, None, f"{message}: infeasible or non-finite solution")
    lam = np.maximum(np.array(lam, dtype=float).reshape(-1), 0.0) if lam is not None else None
    return QPSolution(x, lam, message)


class _LibraryBackend:
    """What the native backends share: the library imported when the backend is made
    (``_module``), lqrl's settings (``_defaults``) under the caller's, and a reset that
    sets the solver up again (``_setup``)."""

    _module = ""
    _defaults: ClassVar[dict[str, Any]] = {}

    def __init__(self, qp: MonotoneQP, options: dict[str, Any] | None = None) -> None:
        self._lib = importlib.import_module(self._module)
        self._qp = qp
        self._settings = {**self._defaults, **(options or {})}
        self._setup()

    def _setup(self) -> None:
        raise NotImplementedError

    def reset(self) -> None:
        self._setup()


class DAQPBackend(_LibraryBackend):
    """DAQP (``daqp.Model``): ``H`` factorized once, each QP from the unconstrained optimum.

    Parameters
    ----------
    qp : MonotoneQP
    options : dict, optional
        DAQP settings replacing :data:`DAQP_OPTIONS` key by key.
    """

    name = "daqp"

    _module, _defaults = "daqp", DAQP_OPTIONS

    def _setup(self) -> None:
        qp = self._qp
        a = np.ascontiguousarray(qp.constraints.toarray()) if qp.nc else np.zeros((0, qp.n))
        model = self._lib.Model()
        unknown = sorted(set(self._settings) - set(model.settings))
        if unknown:
            raise fail("solver_options", f"DAQP settings (one of {sorted(model.settings)})",
                       unknown)
        try:
            model.setup(np.ascontiguousarray(qp.hessian), np.zeros(qp.n), a, np.zeros(qp.nc),
                        np.full(qp.nc, -_INF), np.zeros(qp.nc, dtype=np.int32))
            model.settings = self._settings
        except (ValueError, TypeError, KeyError) as exc:
            raise SolverError(f"solver: DAQP refused the QP or its settings: {exc}") from exc
        self._model = model

    def solve(self, g: np.ndarray, warm_start: np.ndarray) -> QPSolution:
        try:
            self._model.update(f=g)
            x, _fval, flag, info = self._model.solve()
        except (RuntimeError, ValueError) as exc:
            return QPSolution(None, None, f"DAQP: {exc}")
        if flag <= 0:
            return QPSolution(None, None, f"DAQP exit flag {flag}")
        return _finish(self._qp, x, info.get("lam"), f"DAQP exit flag {flag}")

class OSQPBackend(_LibraryBackend):
    """OSQP (``osqp.OSQP``): set up once, ``update(q=g)`` and a warm start per QP.

    Parameters
    ----------
    qp : MonotoneQP
    options : dict, optional
        OSQP settings replacing :data:`OSQP_OPTIONS` key by key.
    """

    name = "osqp"

    _module, _defaults = "osqp", OSQP_OPTIONS

    def _setup(self) -> None:
        qp = self._qp
        solver = self._lib.OSQP()
        try:
            solver.setup(sp.triu(sp.csc_matrix(qp.hessian), format="csc"), np.zeros(qp.n),
                         sp.csc_matrix(qp.constraints), np.full(qp.nc, -np.inf),
                         np.zeros(qp.nc), **self._settings)
        except (ValueError, TypeError, RuntimeError) as exc:
            if "settings" in str(exc):
                raise fail("solver_options", "OSQP settings", str(exc)) from exc
            raise SolverError(f"solver: OSQP refused the QP: {exc}") from exc
        self._solver = solver

    def solve(self, g: np.ndarray, warm_start: np.ndarray) -> QPSolution:
        qp = self._qp
        try:
            self._solver.update(q=g)
            self._solver.warm_start(x=warm_start)
            with quiet_stdout():             # OSQP prints a note on polishing
                res = self._solver.solve(raise_error=False)
        except (RuntimeError, ValueError, TypeError) as exc:
            return QPSolution(None, None, f"OSQP: {exc}")
        status = str(res.info.status)
        if res.info.status_val != self._lib.SolverStatus.OSQP_SOLVED:
            return QPSolution(None, None, f"OSQP: {status}")
        return _finish(qp, res.x, res.y, f"OSQP: {status}")

class ProxQPBackend(_LibraryBackend):
    """ProxQP dense (``proxsuite.proxqp.dense.QP``): ``update(g=g)`` per QP, warm-started
    from the previous result.

    Parameters
    ----------
    qp : MonotoneQP
    options : dict, optional
        ProxQP settings (attributes of ``QP.settings``) replacing :data:`PROXQP_OPTIONS`.
    """

    name = "proxsuite"

    _module, _defaults = "proxsuite", PROXQP_OPTIONS

    def _setup(self) -> None:
        proxqp = self._lib.proxqp
        qp = self._qp
        solver = proxqp.dense.QP(qp.n, 0, qp.nc)
        unknown = sorted(k for k in self._settings if not hasattr(solver.settings, k))
        if unknown:
            raise fail("solver_options", "ProxQP settings (attributes of QP.settings)",
                       unknown)
        try:
            for key, value in self._settings.items():
                setattr(solver.settings, key, value)
            solver.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            # proxsuite may keep views of these arrays: they live as long as the solver
            self._arrays = (np.ascontiguousarray(qp.hessian), np.zeros(qp.n),
                            np.ascontiguousarray(qp.constraints.toarray()),
                            np.full(qp.nc, -_INF), np.zeros(qp.nc))
            h, g0, c, low, up = self._arrays
            solver.init(h, g0, None, None, c, low, up)
            # a first solve (of g = 0, ϑ = 0): warm starting from a previous result
            # right after init, with none yet, crashes proxsuite 0.8
            solver.solve()
        except (AttributeError, TypeError, ValueError, RuntimeError) as exc:
            raise SolverError(f"solver: ProxQP refused the QP or its settings: {exc}") from exc
        self._solver = solver

    def solve(self, g: np.ndarray, warm_start: np.ndarray) -> QPSolution:
        proxqp = self._lib.proxqp
        try:
            self._g = np.array(g, dtype=float)          # kept alive, as in _setup
            self._solver.update(g=self._g)
            self._solver.solve()
        except (RuntimeError, ValueError, TypeError) as exc:
            return QPSolution(None, None, f"ProxQP: {exc}")
        qp = self._qp
        status = self._solver.results.info.status
        if status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            return QPSolution(None, None, f"ProxQP: {status}")
        return _finish(qp, self._solver.results.x, self._solver.results.z, f"ProxQP: {status}")
