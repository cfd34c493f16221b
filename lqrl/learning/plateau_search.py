"""A primal active-set method on plateaus for the QPs of difference constraints.

:class:`PlateauActiveSet` finds the working set of the next QP from the previous
solution: plateaus of equal parameters (:mod:`lqrl.learning.plateau_set`) are split
and merged along the gradient, the multipliers come from maximum flows on the
constraint graph (:mod:`lqrl.learning.graphs`), and a candidate counts only if it
passes the QP's KKT conditions.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

from lqrl.learning.graphs import arc_flows, csr_by_rows, label_sum
from lqrl.learning.plateau_set import Partition, difference_system, reduced_hessian

__all__ = ["PlateauActiveSet", "balanced_round"]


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
         self._unique) = difference_system(hessian, constraints)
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
                hp, hr = reduced_hessian(self._h, labels, k)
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
        cap = balanced_round(e * unit, labels)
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
        cap = balanced_round(r * unit, labels)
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


def balanced_round(values: np.ndarray, labels: np.ndarray) -> np.ndarray:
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
