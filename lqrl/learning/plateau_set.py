"""A working set of difference constraints as plateaus, and the QP re-solved on it.

For the difference constraints of eq. (12), ``s (ϑ_i - ϑ_j) <= 0`` between
neighbouring RBF parameters, a working set is a graph on the RBF centres whose
connected components are plateaus of equal parameters. :class:`DifferenceActiveSet`
re-solves a QP on a remembered working set in the plateau values (also with
linearly dependent rows) and corrects a known certificate on a spanning forest;
a candidate counts only if it passes the QP's KKT conditions to ``rtol = 1e-9``
(:mod:`lqrl.learning.active_set`). :class:`~lqrl.learning.plateau_search.PlateauActiveSet`
finds the next working set when the remembered one no longer holds.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack
from scipy.sparse.linalg import splu

from lqrl._validation import fail
from lqrl.learning.graphs import (
    SubtreeSums,
    difference_rows,
    forest_in_order,
    unique_pairs,
)

__all__ = ["DifferenceActiveSet", "Partition", "difference_system", "reduced_hessian"]


def difference_system(hessian: np.ndarray, constraints: sp.spmatrix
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


def reduced_hessian(h: np.ndarray, labels: np.ndarray,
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
         self._unique) = difference_system(hessian, constraints)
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
            hp, hr = reduced_hessian(self._h, labels, k)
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
