"""CasADi conic plugins behind :class:`~lqrl.learning.qp_backends.QPBackend`: qpOASES
(the paper's solver, ``"qpoases"``) and any other plugin (``"casadi:<plugin>"``).

The ``conic`` object is created once and called again for each QP, which lets
qpOASES hot-start from the previous active set; the previous solution is passed
as the initial guess ``x0`` for plugins that read one.
"""

from __future__ import annotations

from typing import Any

import casadi
import numpy as np
import scipy.sparse as sp

from lqrl._validation import fail
from lqrl.errors import SolverError
from lqrl.learning.qp_backends import MonotoneQP, QPSolution, quiet_stdout

__all__ = ["CASADI_OPTIONS", "CasadiBackend"]

#: lqrl's options per CasADi plugin (replaced by a fit's ``solver_options``).
CASADI_OPTIONS: dict[str, dict[str, Any]] = {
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


def _to_dm(matrix: Any) -> casadi.DM:
    csc = sp.csc_matrix(matrix)
    csc.sort_indices()
    sparsity = casadi.Sparsity(csc.shape[0], csc.shape[1], csc.indptr.tolist(),
                               csc.indices.tolist())
    return casadi.DM(sparsity, csc.data.tolist())


class CasadiBackend:
    """One CasADi ``conic`` for a :class:`~lqrl.learning.qp_backends.MonotoneQP`.

    Parameters
    ----------
    qp : MonotoneQP
    plugin : str
        The CasADi conic plugin (``"qpoases"``, ``"highs"``, ...).
    options : dict, optional
        Options of :func:`casadi.conic`, replacing :data:`CASADI_OPTIONS`' entry.
    parameter : str
        The parameter named if the plugin is unknown.
    """

    def __init__(self, qp: MonotoneQP, plugin: str, options: dict[str, Any] | None = None,
                 parameter: str = "solver") -> None:
        if not casadi.has_conic(plugin):
            raise fail(parameter, "a CasADi conic plugin that this CasADi has (e.g. "
                       "'casadi:highs')", plugin)
        self.name = plugin if plugin == "qpoases" else f"casadi:{plugin}"
        self._plugin = plugin
        self._h = _to_dm(sp.csc_matrix(qp.hessian))
        self._a = _to_dm(qp.constraints) if qp.nc else casadi.DM(0, qp.n)
        opts = dict(CASADI_OPTIONS.get(plugin, {}) if options is None else options)
        opts.setdefault("error_on_fail", False)
        self._options = opts
        self._build()

    def _build(self) -> None:
        """Create the conic (a fresh instance starts cold: no active set to hot-start from)."""
        try:
            with quiet_stdout():
                self._conic = casadi.conic("monotone_fit", self._plugin,
                                           {"h": self._h.sparsity(), "a": self._a.sparsity()},
                                           self._options)
        except RuntimeError as exc:
            raise SolverError(
                f"solver: could not build the CasADi conic {self._plugin!r}: {exc}") from exc
        self._first_call = True

    def solve(self, g: np.ndarray, warm_start: np.ndarray) -> QPSolution:
        args = {"h": self._h, "g": g, "a": self._a, "lba": -np.inf, "uba": 0.0,
                "x0": warm_start}
        try:
            if self._first_call:
                with quiet_stdout():   # qpOASES prints its banner on the first solve
                    res = self._conic(**args)
                self._first_call = False
            else:
                res = self._conic(**args)
        except RuntimeError as exc:  # a solver that throws counts as a failure too
            return QPSolution(None, None, str(exc).splitlines()[0] if str(exc) else "error")
        stats = self._conic.stats()
        message = str(stats.get("return_status", ""))
        if not stats.get("success", False):
            return QPSolution(None, None, message)
        x = np.asarray(res["x"], dtype=float).reshape(-1)
        if not np.all(np.isfinite(x)):
            return QPSolution(None, None, "non-finite solution")
        lam = np.maximum(np.asarray(res["lam_a"], dtype=float).reshape(-1), 0.0)
        return QPSolution(x, lam, message)

    def reset(self) -> None:
        self._build()
