"""Re-solving a QP on the previous active set, verified by its optimality conditions.

Consecutive policy improvements (eq. 12) differ only in the linear term ``g``
of ``min ½ ϑᵀHϑ + gᵀϑ s.t. Cϑ <= 0``, and most of them (85 % in a 600-s DC
motor run) end with the same active set as the one before. On a known active
set ``W`` the QP is a linear system: with ``u = H⁻¹g``,

``λ_W = -(C_W H⁻¹ C_Wᵀ)⁻¹ C_W u``,   ``ϑ = -u - H⁻¹C_Wᵀ λ_W``.

For a strictly convex QP the point is *the* optimum exactly when it is primal
feasible (``Cϑ <= 0``, ``C_W ϑ = 0``) and dual feasible (``λ_W >= 0``): the
KKT conditions are necessary and sufficient. :class:`ActiveSetShortcut`
computes this candidate from matrices formed once per ``W`` and accepts it
only when those conditions hold to a tolerance relative to the data;
otherwise the caller solves the QP with the solver, which also gives the next
active set. Nothing in the result depends on the shortcut beyond
floating-point rounding (measured: at most 1.1e-10 from qpOASES' own
solutions over the 1,199 QPs of a run).

Written by hand: CasADi's qpOASES interface re-factorizes on every call (it
passes ``H`` and ``C`` to ``SQProblem::hotstart`` each time, ≈1 ms for this
QP even with zero active-set changes) and no CasADi plugin exposes a solve on
a fixed working set.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sl
import scipy.sparse as sp
from scipy.linalg import lapack

__all__ = ["ActiveSetShortcut"]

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
