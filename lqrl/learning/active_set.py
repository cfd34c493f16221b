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
  :class:`DifferenceActiveSet` re-solves a QP on a remembered working set in the
  plateau values (also with linearly dependent rows) and corrects a known
  certificate on a spanning forest; :class:`PlateauActiveSet` is a primal
  active-set method on plateaus that finds the next working set from the
  previous solution, with maximum flows for the multipliers.
  :class:`WorkingSetBackend` puts both in front of the backend on large fits
  (:data:`lqrl.learning.monotone_fit.LARGE_FIT_SIZE`), where they are faster than
  every library measured (``docs/performance.md``).

The graph algorithms are in :mod:`lqrl.learning.graphs`.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import scipy.linalg as sl
import scipy.sparse as sp
from scipy.linalg import lapack
from scipy.sparse.linalg import splu

from lqrl._validation import fail
from lqrl.learning.graphs import (
    SubtreeSums,
    arc_flows,
    csr_by_rows,
    difference_rows,
    forest_in_order,
    label_sum,
    unique_pairs,
)
from lqrl.learning.qp_backends import MonotoneQP, QPBackend, QPSolution

__all__ = ["ACTIVE_ATOL", "ActiveSetShortcut", "DifferenceActiveSet", "Partition",
           "PlateauActiveSet", "ShortcutBackend", "WorkingSetBackend"]

#: Constraint matrices up to this many entries are kept dense.
_DENSE_MAX = 100_000



def _difference_system(hessian: np.ndarray, constraints: sp.spmatrix
                       ) -> tuple[np.ndarray, sp.csr_matrix, np.ndarray, np.ndarray,
                                  np.ndarray, bool]:
    """The QP's Hessian and its difference constraints ``s_k (ϑ_i - ϑ_j) <= 0`` as
    edges: ``(H, C, i, j, s, unique)``, ``unique`` if no two rows join the same pair."""
    h = np.asarray(hessian, dtype=float)
    c = sp.csr_matrix(constraints)
    pairs = difference_rows(c)
    if pairs is None:
        raise fail("constraints", "rows s (e_i - e_j) with s > 0 (difference constraints)",
                   "a row with other entries")
    i, j = pairs
    scale = np.asarray(abs(c).max(axis=1).todense()).reshape(-1)
    return h, c, i, j, scale, unique_pairs(i, j, h.shape[0])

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


class Partition(NamedTuple):
    """Plateaus of a working set of difference rows, factorized.

    The plateaus are the connected components of the graph whose edges are the
    working rows; ``P`` (n, k) is their 0/1 membership matrix, ``ϑ = P z`` on
    the working set.

    Attributes
    ----------
    rows : ndarray of int
        Indices of the working-set rows of ``C``, ascending.
    labels : ndarray of int, shape (n,)
        Each parameter's plateau, ``0, ..., k - 1``.
    k : int
        Number of plateaus.
    hp : ndarray, shape (n, k)
        ``H P``.
    chol : ndarray, shape (k, k)
        The lower Cholesky factor of ``PᵀHP`` (LAPACK ``dpotrf`` layout: only
        the lower triangle is meaningful).
    """

    rows: np.ndarray
    labels: np.ndarray
    k: int
    hp: np.ndarray
    chol: np.ndarray


def _reduced_hessian(h: np.ndarray, labels: np.ndarray,
                     k: int) -> tuple[np.ndarray, np.ndarray]:
    """``H P`` (n, k) and ``PᵀHP`` (k, k) for the membership matrix ``P`` of ``labels``
    (``H`` symmetric); ``Pᵀ`` is built directly in CSR form."""
    n = labels.size
    order = np.argsort(labels, kind="stable")
    counts = np.bincount(labels, minlength=k)
    indptr = np.concatenate([[0], np.cumsum(counts)])
    pt = sp.csr_matrix((np.ones(n), order, indptr), shape=(k, n))
    pth = pt @ h                                      # Pᵀ H, (k, n)
    return pth.T, pt @ pth.T


class DifferenceActiveSet:
    """Solve ``min ½ϑᵀHϑ + gᵀϑ s.t. Cϑ <= 0`` on a working set of difference constraints.

    For constraints whose rows are differences ``s (e_i - e_j)`` (the
    monotonicity constraints of eq. 12), ``C_W ϑ = 0`` says that ``ϑ`` is
    constant on each connected component of the graph whose edges are the
    rows of ``W``. The working-set QP is solved in the component values ``z``
    (``ϑ = P z``, ``P`` the 0/1 membership matrix): ``PᵀHP z = -Pᵀg``, a
    positive definite system even when the active rows are linearly dependent
    (cycles: whole plateaus of equal parameters, common in a monotone fit of
    bang-bang targets, where :class:`ActiveSetShortcut` gives up).

    With cycles the multipliers are not unique, so they are not solved for:
    a known nonnegative certificate ``λ₀`` (the solver's multipliers, or the
    last accepted ones) is corrected on a spanning forest ``T`` of ``W``
    (built from the rows with the largest ``λ₀`` first), where the
    correction is unique: ``λ = λ₀ + δ_T`` with ``C_Wᵀλ = -(Hϑ + g)``. The
    candidate is accepted only if it is primal feasible and ``λ >= 0``: then
    the KKT conditions hold, and it is *the* optimum.

    Parameters
    ----------
    hessian : ndarray, shape (n, n)
        Positive definite ``H``.
    constraints : scipy.sparse matrix, shape (nc, n)
        ``C``; every row must be a difference ``s (e_i - e_j)``, ``s > 0``.
    rtol : float
        Relative tolerance of the feasibility and multiplier-sign checks.
    """

    def __init__(self, hessian: np.ndarray, constraints: sp.spmatrix,
                 rtol: float = 1e-9) -> None:
        (self._h, self._c, self._i, self._j, self._s,
         self._unique) = _difference_system(hessian, constraints)
        self.rtol = float(rtol)
        self._active: np.ndarray | None = None
        self._lam: np.ndarray | None = None
        self._factors: tuple | None = None
        self._stale = False
        self._given: Partition | None = None
        self._partition: Partition | None = None

    @property
    def nc(self) -> int:
        """Number of constraint rows."""
        return int(self._c.shape[0])

    @property
    def active(self) -> np.ndarray | None:
        """Indices of the working-set rows (None before the first)."""
        return self._active

    def remember(self, x: np.ndarray, multipliers: np.ndarray, atol: float = 0.0,
                 partition: Partition | None = None) -> None:
        """Take a working set and a certificate to correct from a solution.

        The working set is the rows with ``C_k x >= -atol`` (primally active); the
        nonnegative part of ``multipliers`` on them is the certificate that
        :meth:`solve` corrects. The set's matrices are formed by the next
        :meth:`solve`.

        Parameters
        ----------
        x : ndarray, shape (n,)
            A solution (e.g. the solver's or :class:`PlateauActiveSet`'s).
        multipliers : ndarray, shape (nc,)
            Its multipliers, one per row of ``C``.
        atol : float
            Rows with ``C_k x >= -atol`` count as active.
        partition : Partition, optional
            Factorized plateaus (e.g. :attr:`PlateauActiveSet.partition`), used
            instead of factorizing again if their ``rows`` are exactly the new
            working set, ignored otherwise.
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        active = np.flatnonzero(self._c @ x >= -atol)
        lam = np.maximum(np.asarray(multipliers, dtype=float).reshape(-1)[active], 0.0)
        self._active, self._lam = active, lam
        self._factors, self._stale = None, True   # formed by the next solve
        self._given = partition if (partition is not None
                                    and np.array_equal(partition.rows, active)) else None

    def forget(self) -> None:
        """Drop the working set."""
        self._active, self._lam, self._factors, self._stale = None, None, None, False
        self._given = None

    @property
    def partition(self) -> Partition | None:
        """The factorized plateaus of the working set (None before they are formed)."""
        return self._partition if self._factors is not None else None

    def _factorize(self) -> None:
        """Components, the reduced Hessian's Cholesky factor and the forest's correction map."""
        from scipy.sparse import csgraph

        self._stale = False
        n = self._h.shape[0]
        w = self._active
        i, j = self._i[w], self._j[w]
        if self._given is not None:
            k, labels, hp, chol = (self._given.k, self._given.labels, self._given.hp,
                                   self._given.chol)
        else:
            graph = sp.csr_matrix((np.ones(w.size), (i, j)), shape=(n, n))
            k, labels = csgraph.connected_components(graph, directed=False)
            hp, hr = _reduced_hessian(self._h, labels, k)
            chol, info = lapack.dpotrf(hr, lower=1)
            if info != 0:
                return
        self._given = None
        self._partition = Partition(w, labels, k, hp, chol)
        order = np.argsort(-self._lam, kind="stable")  # large multipliers first
        tree = order[forest_in_order(i[order], j[order], n, self._unique)]
        m_t: SubtreeSums | Any | None = None
        if tree.size and self._unique:
            m_t = SubtreeSums(self._i[w[tree]], self._j[w[tree]], self._s[w[tree]], labels)
        elif tree.size:
            # δ_T = (C_T C_Tᵀ)⁻¹ C_T e for e in range(C_Tᵀ); C_T C_Tᵀ is sparse (a forest's
            # edge Laplacian), so a sparse LU instead of a dense Cholesky of (n - k)²
            c_t = self._c[w[tree]].tocsc()            # (n - k, n), full row rank
            try:
                m_t = splu(sp.csc_matrix(c_t @ c_t.T))
            except RuntimeError:                        # exactly singular: not a forest
                return
        self._factors = (labels, k, hp, chol, tree, m_t)

    def _rows_times(self, rows: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``C_rows x`` from the difference structure."""
        return self._s[rows] * (x[self._i[rows]] - x[self._j[rows]])

    def _transpose_times(self, rows: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """``C_rowsᵀ λ`` from the difference structure."""
        n = self._h.shape[0]
        v = self._s[rows] * lam
        return (np.bincount(self._i[rows], weights=v, minlength=n)
                - np.bincount(self._j[rows], weights=v, minlength=n))

    def solve(self, g: np.ndarray) -> np.ndarray | None:
        """The optimum for the linear term ``g`` if the working set is its active set
        (None when a check fails or there is no working set)."""
        if self._stale:
            self._factorize()
        if self._factors is None:
            return None
        labels, k, hp, chol, tree, m_t = self._factors
        w = self._active
        g = np.asarray(g, dtype=float).reshape(-1)
        z = -lapack.dpotrs(chol, np.bincount(labels, weights=g, minlength=k), lower=1)[0]
        x = z[labels]
        scale = self.rtol * max(1.0, float(np.abs(x).max()))
        cx = self._s * (x[self._i] - x[self._j])
        if not np.all(np.isfinite(x)) or cx.max(initial=0.0) > scale:
            return None
        r = -(hp @ z + g)
        lam = self._lam.copy()
        if m_t is not None:
            wt = w[tree]
            e = r - self._transpose_times(w, lam)
            lam[tree] += m_t.solve(e if isinstance(m_t, SubtreeSums)
                                   else self._rows_times(wt, e))
        gscale = self.rtol * max(1.0, float(np.abs(g).max()))
        if lam.size and lam.min() < -gscale:
            return None
        if np.abs(self._transpose_times(w, lam) - r).max(initial=0.0) > gscale:
            return None
        self._lam = lam
        return x


class PlateauActiveSet:
    """Primal active-set method for ``min ½ϑᵀHϑ + gᵀϑ s.t. Cϑ <= 0``, difference rows.

    A warm-started working-set finder for :class:`DifferenceActiveSet`: from a
    feasible point (the previous improvement's solution: the constraints do
    not change between improvements) it iterates in the space of plateaus
    (connected components of the working set), so each step costs a Cholesky
    factorization of the reduced Hessian ``PᵀHP`` (one row and column per
    plateau; a few dozen on a bang-bang fit of 625 parameters). A step towards
    the working-set optimum stops at the first blocking constraints, which join
    the working set and merge plateaus: the next ``PᵀHP`` sums rows and columns
    of the last one instead of being formed from ``H``. At a working set's
    optimum the multipliers are a flow on the working rows; a maximum flow
    either gives them (the KKT point is found) or its minimum cut is the upper
    set whose raising lowers the objective most, and the working rows entering
    it leave (see :meth:`_closure`). Nothing here is trusted: the result goes
    to :class:`DifferenceActiveSet`, which accepts it only if the KKT
    conditions hold.

    Parameters
    ----------
    hessian : ndarray, shape (n, n)
        Positive definite ``H``.
    constraints : scipy.sparse matrix, shape (nc, n)
        Rows ``s (e_i - e_j)``, ``s > 0``.
    max_iterations : int
        Steps before giving up (then :meth:`solve` returns None).
    """

    def __init__(self, hessian: np.ndarray, constraints: sp.spmatrix,
                 max_iterations: int = 200) -> None:
        (self._h, self._c, self._i, self._j, self._s,
         self._unique) = _difference_system(hessian, constraints)
        self.max_iterations = int(max_iterations)
        #: Steps taken by the last :meth:`solve`.
        self.iterations = 0
        #: Plateaus of the last solution's working set (None if the last solve failed).
        self.partition: Partition | None = None

    def solve(self, g: np.ndarray, x0: np.ndarray, atol: float = 0.0,
              start: Partition | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """Optimum candidate and multipliers ``(ϑ, λ)`` from the feasible start ``x0``.

        The final working set's plateaus are left in :attr:`partition`.

        Parameters
        ----------
        g : ndarray, shape (n,)
            The linear term.
        x0 : ndarray, shape (n,)
            A feasible start (``C x0 <= 0``), e.g. the previous QP's solution.
        atol : float
            Rows with ``C_k x0 >= -atol`` count as active at ``x0``.
        start : Partition, optional
            Factorized plateaus (e.g. :attr:`DifferenceActiveSet.partition`), used
            instead of the first factorization if their ``rows`` are exactly those
            active at ``x0``, ignored otherwise.

        Returns
        -------
        tuple of ndarray or None
            ``(ϑ, λ)``, shapes (n,) and (nc,): the candidate and its nonnegative
            multipliers (a flow rounded to 2⁻²⁰ of the largest residual, see
            :meth:`refine`); None if ``x0`` is infeasible or the iteration limit
            is reached.
        """
        self.partition = None
        from scipy.sparse import csgraph

        g = np.asarray(g, dtype=float).reshape(-1)
        x = np.asarray(x0, dtype=float).reshape(-1).copy()
        n, nc = x.size, self._c.shape[0]
        cx = self._c @ x
        scale = max(1.0, float(np.abs(x).max()))
        if cx.max(initial=0.0) > max(atol, 1e-9 * scale):
            return None
        work = cx >= -atol
        block: np.ndarray | None = None       # rows that joined the working set last step
        for it in range(1, self.max_iterations + 1):
            self.iterations = it
            w = np.flatnonzero(work)
            if it == 1 and start is not None and np.array_equal(start.rows, w):
                k, labels, hp, chol = start.k, start.labels, start.hp, start.chol
                hr = None
            elif block is not None:
                # the blocking rows join plateaus: sum their rows and columns of PᵀHP
                # and columns of HP instead of forming them again from H
                a, b = labels[self._i[block]], labels[self._j[block]]
                kk, cmap = csgraph.connected_components(
                    sp.csr_matrix((np.ones(a.size), (a, b)), shape=(k, k)), directed=False)
                mt = sp.csr_matrix((np.ones(k), cmap, np.arange(k + 1)), shape=(k, kk)).T
                if hr is None:
                    hr = np.asarray(label_sum(hp, labels, k))
                hp = np.asarray(mt @ hp.T).T
                hr = np.asarray(mt @ np.asarray(mt @ hr).T)
                labels, k = cmap[labels], kk
                chol, info = lapack.dpotrf(hr, lower=1)
                if info != 0:
                    return None
            else:
                graph = sp.csr_matrix((np.ones(w.size), (self._i[w], self._j[w])),
                                      shape=(n, n))
                k, labels = csgraph.connected_components(graph, directed=False)
                hp, hr = _reduced_hessian(self._h, labels, k)
                chol, info = lapack.dpotrf(hr, lower=1)
                if info != 0:
                    return None
            block = None
            gr = np.bincount(labels, weights=g, minlength=k)
            z = -lapack.dpotrs(chol, gr, lower=1)[0]
            xw = z[labels]
            d = xw - x
            cd = self._s * (d[self._i] - d[self._j])
            cx = self._s * (x[self._i] - x[self._j])
            grow = (~work) & (cd > 1e-14 * max(1.0, float(np.abs(d).max())))
            if grow.any():
                steps = -cx[grow] / cd[grow]
                alpha = float(max(0.0, steps.min()))
                if alpha < 1.0:
                    x = x + alpha * d
                    block = np.flatnonzero(grow)[steps <= alpha * (1 + 1e-12) + 1e-15]
                    work[block] = True
                    continue
            x = xw
            lam, enter = self._closure(w, x, g, labels, hp @ z)
            if enter is None:
                full = np.zeros(nc)
                full[w] = lam
                self.partition = Partition(w, labels, k, hp, chol)
                return x, full
            work[enter] = False
        return None

    def refine(self, x: np.ndarray, g: np.ndarray, multipliers: np.ndarray,
               rows: np.ndarray) -> np.ndarray | None:
        """Multipliers of ``rows`` closer to an exact certificate than ``multipliers``.

        :meth:`solve`'s multipliers are a flow rounded to 2⁻²⁰ of the largest
        residual; an exact certificate then needs a correction of that size, which
        may take a row whose multiplier is (nearly) zero negative. This routes the
        remaining residual ``e = -(Hϑ + g) - C_Wᵀλ`` as a second flow, on arcs that
        may raise each row's multiplier without bound or lower it to zero, so the
        error drops to 2⁻²⁰ of ``e``.

        Parameters
        ----------
        x : ndarray, shape (n,)
            The candidate ``ϑ`` (e.g. from :meth:`solve`).
        g : ndarray, shape (n,)
            The linear term.
        multipliers : ndarray, shape (nc,)
            The multipliers to refine, one per row of ``C`` (negative entries
            count as zero).
        rows : ndarray of int
            The working set ``W``: the rows whose multipliers may change.

        Returns
        -------
        ndarray or None
            The refined multipliers, shape (nc,), nonnegative (rows outside
            ``rows`` keep ``multipliers``' nonnegative part); None if the flow
            cannot carry ``e`` or two rows join the same pair of entries.
        """
        from scipy.sparse import csgraph

        if not self._unique:
            return None
        n = x.size
        w = np.asarray(rows)
        lam = np.maximum(np.asarray(multipliers, dtype=float).reshape(-1), 0.0)
        sv = self._s[w] * lam[w]
        e = -(self._h @ x + g) - (np.bincount(self._i[w], weights=sv, minlength=n)
                                  - np.bincount(self._j[w], weights=sv, minlength=n))
        top = float(np.abs(e).max(initial=0.0))
        if w.size == 0 or top == 0.0:
            return lam
        graph = sp.csr_matrix((np.ones(w.size), (self._i[w], self._j[w])), shape=(n, n))
        _, labels = csgraph.connected_components(graph, directed=False)
        unit = 2.0**20 / top
        cap = _balanced_round(e * unit, labels)
        src, snk = n, n + 1
        pos, neg = np.flatnonzero(cap > 0), np.flatnonzero(cap < 0)
        down = np.minimum(np.floor(sv * unit), 2.0**30).astype(np.int64)
        tails = np.concatenate([self._i[w], self._j[w], np.full(pos.size, src), neg])
        heads = np.concatenate([self._j[w], self._i[w], pos, np.full(neg.size, snk)])
        caps = np.concatenate([np.full(w.size, 2**30), down, cap[pos], -cap[neg]])
        keep = caps > 0
        value, f = arc_flows(tails[keep], heads[keep], caps[keep], src, snk, n + 2)
        if value != int(cap[pos].sum(dtype=np.int64)):
            return None
        # the forward arcs (all kept: capacity 2³⁰) carry the net change of each row
        out = lam.copy()
        out[w] = np.maximum(lam[w] + f[:w.size] / unit / self._s[w], 0.0)
        return out

    def _closure(self, w: np.ndarray, x: np.ndarray, g: np.ndarray, labels: np.ndarray,
                 hx: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """Multipliers of the working rows, or the rows to drop.

        With ``r = -(Hϑ + g)``, the multipliers are a flow on the working rows
        (row ``k``: ``ϑ_i <= ϑ_j``, an edge ``i → j``) with net outflow ``r`` at
        each node. A maximum flow from ``r⁺`` to ``r⁻`` (capacities scaled to
        integers) either carries all of ``Σ r⁺`` — the flow is then the
        multipliers — or its minimum cut is the upper set ``S`` of largest
        ``Σ_S r``, which the objective wants raised: the working rows entering
        ``S`` are returned to be dropped (``None`` when there are none).
        """
        from scipy.sparse.csgraph import breadth_first_order

        n = x.size
        r = -((self._h @ x if hx is None else hx) + g)
        top = float(np.abs(r).max(initial=0.0))
        if w.size == 0 or top == 0.0:
            return np.zeros(w.size), None
        unit = 2.0**20 / top          # maximum_flow's capacities are int32
        cap = _balanced_round(r * unit, labels)
        big = np.int32(2**30)
        src, snk = n, n + 1
        pos, neg = np.flatnonzero(cap > 0), np.flatnonzero(cap < 0)
        tails = np.concatenate([self._i[w], np.full(pos.size, src), neg])
        heads = np.concatenate([self._j[w], pos, np.full(neg.size, snk)])
        caps = np.concatenate([np.full(w.size, big), cap[pos], -cap[neg]])
        total = int(cap[pos].sum(dtype=np.int64))
        if not self._unique:      # arcs joining the same nodes: add them up in sparse form
            return self._closure_sparse(w, tails, heads, caps, total, unit)
        value, f = arc_flows(tails, heads, caps, src, snk, n + 2)
        size = n + 2
        if value == total:
            return np.maximum(f[:w.size], 0) / unit / self._s[w], None
        # the residual graph: forward arcs with spare capacity, reversed arcs with flow
        spare, back = caps - f > 0, f > 0
        rt = np.concatenate([tails[spare], heads[back]])
        rh = np.concatenate([heads[spare], tails[back]])
        order = np.argsort(rt, kind="stable")
        residual = csr_by_rows(np.ones(rt.size), rt[order], rh[order], size)
        reach = np.zeros(size, dtype=bool)
        reach[breadth_first_order(residual, src, directed=True,
                                  return_predecessors=False)] = True
        enter = (~reach[self._i[w]]) & reach[self._j[w]]
        return np.zeros(w.size), w[enter] if enter.any() else None

    def _closure_sparse(self, w: np.ndarray, tails: np.ndarray, heads: np.ndarray,
                        caps: np.ndarray, total: int,
                        unit: float) -> tuple[np.ndarray, np.ndarray | None]:
        """:meth:`_closure`'s flow and cut in scipy.sparse arithmetic, which adds up arcs
        joining the same two nodes."""
        from scipy.sparse.csgraph import breadth_first_order, maximum_flow

        size = self._h.shape[0] + 2
        graph = sp.csr_matrix((caps, (tails, heads)), shape=(size, size), dtype=np.int32)
        res = maximum_flow(graph, size - 2, size - 1)
        flow = res.flow.tocsr()
        if res.flow_value == total:
            f = np.asarray(flow[self._i[w], self._j[w]]).reshape(-1)
            return np.maximum(f, 0) / unit / self._s[w], None
        residual = (graph - flow).tocsr()
        residual.data[residual.data < 0] = 0
        residual.eliminate_zeros()
        reach = np.zeros(size, dtype=bool)
        reach[breadth_first_order(residual, size - 2, directed=True,
                                  return_predecessors=False)] = True
        enter = (~reach[self._i[w]]) & reach[self._j[w]]
        return np.zeros(w.size), w[enter] if enter.any() else None


def _balanced_round(values: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """``values`` rounded to int32 so that the sum over each label is its sum rounded
    (largest-remainder rounding within each label)."""
    low = np.floor(values)
    frac = values - low
    k = int(labels.max()) + 1
    need = np.rint(np.bincount(labels, weights=values, minlength=k)
                   - np.bincount(labels, weights=low, minlength=k)).astype(np.int64)
    order = np.lexsort((-frac, labels))                  # by label, largest remainder first
    sorted_labels = labels[order]
    starts = np.searchsorted(sorted_labels, np.arange(k))
    rank = np.arange(values.size) - starts[sorted_labels]
    up = np.zeros(values.size, dtype=bool)
    up[order] = rank < need[sorted_labels]
    return (low + up).astype(np.int32)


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
