"""Re-solving a QP on the previous active set, verified by its optimality conditions.

Consecutive policy improvements (eq. 12) differ only in the linear term ``g``
of ``min ½ ϑᵀHϑ + gᵀϑ s.t. Cϑ <= 0``, and many of them end with the same active
set as the one before. On a known working set ``W`` the QP is a linear system,
and for a strictly convex QP its solution is *the* optimum exactly when it is
primal feasible (``Cϑ <= 0``, ``C_W ϑ = 0``) and dual feasible (``λ_W >= 0``): the
KKT conditions are necessary and sufficient. Each method here accepts a
candidate only if those conditions hold to ``rtol = 1e-9``, and hands the QP to a
library (:mod:`lqrl.learning.qp_backends`) otherwise:

- :class:`ActiveSetShortcut` (in :class:`ShortcutBackend`) solves the KKT system on
  the previous solution's active set from matrices formed once per set: two
  matrix-vector products. It stands in front of the CasADi backends on small
  fits, whose every call costs about 1 ms even when nothing changes (CasADi's
  qpOASES interface passes ``H`` and ``C`` to ``SQProblem::hotstart`` each time);
  in front of DAQP it would lengthen the tail (``docs/performance.md``).
- For the difference constraints of eq. (12), ``s (ϑ_i - ϑ_j) <= 0`` between
  neighbouring RBF parameters, a working set is a graph on the RBF centres whose
  connected components are plateaus of equal parameters:
  :class:`~lqrl.learning.plateau_set.DifferenceActiveSet` re-solves a QP on a
  remembered working set in the plateau values (also with linearly dependent
  rows) and corrects a known certificate on a spanning forest;
  :class:`~lqrl.learning.plateau_search.PlateauActiveSet` is a primal active-set
  method on plateaus that finds the next working set from the previous solution,
  with maximum flows for the multipliers.
  :class:`WorkingSetBackend` puts both in front of the backend on large fits
  (:data:`lqrl.learning.monotone_fit.LARGE_FIT_SIZE`), where they are faster than
  every library measured (``docs/performance.md``).

The graph algorithms are in :mod:`lqrl.learning.graphs`.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sl
import scipy.sparse as sp
from scipy.linalg import lapack

from lqrl.learning.plateau_search import PlateauActiveSet
from lqrl.learning.plateau_set import DifferenceActiveSet
from lqrl.learning.qp_backends import MonotoneQP, QPBackend, QPSolution

__all__ = ["ACTIVE_ATOL", "ActiveSetShortcut", "ShortcutBackend", "WorkingSetBackend"]

#: Constraint matrices up to this many entries are kept dense.
_DENSE_MAX = 100_000



class ActiveSetShortcut:
    """Solve ``min ½ϑᵀHϑ + gᵀϑ s.t. Cϑ <= 0`` on a remembered active set.

    Parameters
    ----------
    hessian : ndarray, shape (n, n)
        Positive definite ``H``.
    constraints : scipy.sparse matrix, shape (nc, n)
        ``C``.
    rtol : float
        Relative tolerance of the feasibility and multiplier-sign checks.
    """

    def __init__(self, hessian: np.ndarray, constraints: sp.spmatrix,
                 rtol: float = 1e-9) -> None:
        hc = sl.cho_factor(np.asarray(hessian, dtype=float))
        self._hinv = sl.cho_solve(hc, np.eye(hc[0].shape[0]))
        # dense where small: row selection and products on an (nc, n) array are
        # cheaper than scipy.sparse's at the DC motor's 144 x 81; sparse where large
        # (a 4-D grid of 5^4 RBFs and two inputs: 50 instead of 12 MiB, C @ x 7.7 ms)
        c = sp.csr_matrix(constraints)
        self._c = c.toarray() if c.shape[0] * c.shape[1] <= _DENSE_MAX else c
        self.rtol = float(rtol)
        self._active: np.ndarray | None = None
        self._factors: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # C_W, P_W, M_W
        self._stale = False          # a remembered set whose matrices are not formed yet

    @property
    def active(self) -> np.ndarray | None:
        """Indices of the remembered active constraints (None before the first)."""
        return self._active

    def remember(self, multipliers: np.ndarray) -> None:
        """Remember the active set of a solution: the rows with ``λ_i > 0``.

        Rows active with a zero multiplier are left out; they stay feasible
        and the candidate keeps them at zero. The set's matrices are formed
        by the next :meth:`solve`, not here: a solve the solver just finished
        is not made longer by work that only the next QP needs.
        """
        active = np.flatnonzero(np.asarray(multipliers, dtype=float).reshape(-1) > 0)
        if self._active is not None and np.array_equal(active, self._active):
            return
        self._active, self._factors, self._stale = active, None, True

    def _factorize(self) -> None:
        """Form ``P_W`` and ``M_W`` for the remembered set ``W``.

        For the set ``W`` the candidate is linear in ``g``: ``ϑ = -P_W g`` and
        ``λ_W = M_W g``, with ``M_W = -S⁻¹ C_W H⁻¹``,
        ``P_W = H⁻¹ + H⁻¹C_Wᵀ M_W`` and ``S = C_W H⁻¹ C_Wᵀ``; both are formed
        once per set, so that a call costs two matrix-vector products. If
        ``S`` is singular or nearly so (linearly dependent active rows), no
        matrices are formed and the QPs go to the solver until the set changes.
        """
        self._stale = False
        active = self._active
        c_w = self._c[active]
        if sp.issparse(c_w):
            c_w = c_w.toarray()
        if active.size == 0:
            self._factors = (c_w, self._hinv, np.zeros((0, self._hinv.shape[0])))
            return
        hinv_ct = self._hinv @ c_w.T
        chol, info = lapack.dpotrf(c_w @ hinv_ct, lower=1)   # S = L Lᵀ
        if info != 0:
            return
        pivots = np.abs(np.diag(chol))
        if pivots.min() <= 1e-7 * pivots.max():    # condition number above ~1e14
            return
        m_w = -lapack.dpotrs(chol, hinv_ct.T, lower=1)[0]
        self._factors = (c_w, self._hinv + hinv_ct @ m_w, m_w)

    def forget(self) -> None:
        """Drop the remembered active set (e.g. after a failed solve)."""
        self._active, self._factors, self._stale = None, None, False

    def solve(self, g: np.ndarray) -> np.ndarray | None:
        """The optimum for the linear term ``g`` if it has the remembered active set.

        Returns None when there is no remembered set or the candidate fails a
        check (then the active set changed, and the QP needs the solver).
        """
        if self._stale:
            self._factorize()
        if self._factors is None:
            return None
        c_w, p_w, m_w = self._factors
        x = -(p_w @ g)
        lam = m_w @ g
        scale = self.rtol * max(1.0, float(np.abs(x).max()))
        cx = self._c @ x
        if not np.all(np.isfinite(x)) or cx.max(initial=0.0) > scale:
            return None
        if lam.size and (lam.min() < -self.rtol * max(1.0, float(np.abs(g).max()))
                         or (c_w @ x).min() < -scale):
            return None
        return x


#: Rows within this of zero, relative to ``max(1, max|ϑ|)``, count as active when a
#: working set is taken from a solution.
ACTIVE_ATOL = 1e-6


def _atol(x: np.ndarray) -> float:
    return ACTIVE_ATOL * max(1.0, float(np.abs(x).max(initial=0.0)))


class WorkingSetBackend:
    """The hand-written path of large fits, in front of a QP backend.

    A :class:`~lqrl.learning.qp_backends.QPBackend` itself: each QP is re-solved on
    the previous working set (:class:`DifferenceActiveSet`); when that candidate
    fails its KKT check, the plateau method (:class:`PlateauActiveSet`) finds the
    new working set from the previous solution (its rounded flow certificate
    refined by a second flow when the check needs it); only if both fail is
    ``fallback`` called, and its solution's working set remembered for the next QP.
    Every solution of the first two passes the QP's KKT conditions to ``rtol = 1e-9``;
    nothing here raises.

    Parameters
    ----------
    qp : MonotoneQP
        Its rows must be differences ``s (e_i - e_j)`` (the constraints of eq. 12).
    fallback : QPBackend
        The library that solves the QPs the hand-written passes cannot.

    Raises
    ------
    InvalidParameterError
        A row of the constraints is not a difference.
    """

    def __init__(self, qp: MonotoneQP, fallback: QPBackend) -> None:
        self.working = DifferenceActiveSet(qp.hessian, qp.constraints)
        self.finder = PlateauActiveSet(qp.hessian, qp.constraints)
        self.fallback = fallback
        self.name = f"working-set+{fallback.name}"
        #: QPs solved by the plateau method (no library call).
        self.finder_solves = 0

    def _hand_written(self, g: np.ndarray, warm_start: np.ndarray) -> QPSolution | None:
        x = self.working.solve(g)
        if x is not None:
            return QPSolution(x, None, "previous working set", reused=True)
        found = self.finder.solve(g, warm_start, _atol(warm_start), self.working.partition)
        if found is None:
            return None
        xf, lam = found
        self.working.remember(xf, lam, _atol(xf), self.finder.partition)
        x = self.working.solve(g)
        if x is None and self.working.active is not None:
            # the flow's rounding left a correction of a zero multiplier negative:
            # a second flow on the remaining residual makes the certificate exact
            lam = self.finder.refine(xf, g, lam, self.working.active)
            if lam is not None:
                self.working.remember(xf, lam, _atol(xf),
                                      self.working.partition or self.finder.partition)
                x = self.working.solve(g)
        if x is None:
            return None
        self.finder_solves += 1
        return QPSolution(x, None, "plateau method")

    def solve(self, g: np.ndarray, warm_start: np.ndarray) -> QPSolution:
        try:
            found = self._hand_written(g, warm_start)
        except (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError):
            found = None                       # the library below decides
        if found is not None:
            return found
        sol = self.fallback.solve(g, warm_start)
        if not sol.ok:
            self.working.forget()
            return sol
        lam = sol.multipliers if sol.multipliers is not None else np.zeros(
            self.working.nc)
        try:
            self.working.remember(sol.x, lam, _atol(sol.x))
            exact = self.working.solve(g)     # the library's working set, KKT-verified
        except (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError):
            exact = None
        return sol if exact is None else QPSolution(exact, None, sol.message)

    def reset(self) -> None:
        self.working.forget()
        self.fallback.reset()


class ShortcutBackend:
    """:class:`ActiveSetShortcut` in front of a QP backend: the backend is called only
    when the QP's active set changed.

    Made by the fit for the CasADi backends on small fits, where every conic call costs
    about 1 ms even when nothing changes (CasADi's qpOASES interface passes ``H`` and
    ``C`` to ``SQProblem::hotstart`` each time); the native libraries are faster alone
    (``docs/performance.md``). A :class:`~lqrl.learning.qp_backends.QPBackend` itself.

    Parameters
    ----------
    qp : MonotoneQP
    fallback : QPBackend
        The backend that solves the QPs whose active set changed; its multipliers
        give the next active set.
    """

    def __init__(self, qp: MonotoneQP, fallback: QPBackend) -> None:
        self.shortcut = ActiveSetShortcut(qp.hessian, qp.constraints)
        self.fallback = fallback
        self.name = f"shortcut+{fallback.name}"

    def solve(self, g: np.ndarray, warm_start: np.ndarray) -> QPSolution:
        x = self.shortcut.solve(g)
        if x is not None:
            return QPSolution(x, None, "previous active set", reused=True)
        sol = self.fallback.solve(g, warm_start)
        if sol.ok and sol.multipliers is not None:
            self.shortcut.remember(sol.multipliers)
        return sol

    def reset(self) -> None:
        self.shortcut.forget()
        self.fallback.reset()
