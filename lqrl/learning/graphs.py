"""Graphs of difference constraints: edges, spanning forests, subtree sums and flows.

The monotonicity constraints of a monotone fit (eq. 12) are differences
``s (ϑ_i - ϑ_j) <= 0`` between the parameters of neighbouring RBF centres, so a
set of them is a graph on the centres: row ``k`` is an edge ``i_k → j_k``. The
QP active sets of :mod:`lqrl.learning.active_set` work on that graph: a working
set's plateaus (parameters held equal) are its connected components, the
multipliers of a working set are a flow on its edges, and a correction of the
multipliers is unique on a spanning forest, where it is a sum over subtrees.
This module holds those graph algorithms, free of any QP: the edges of a
difference matrix (:func:`difference_rows`, :func:`unique_pairs`), spanning
forests (:func:`spanning_forest`, :func:`forest_in_order`), the forest system
``C_Tᵀ δ = e`` (:class:`SubtreeSums`), sums per component (:func:`label_sum`)
and maximum flows on arc arrays (:func:`arc_flows`, :func:`csr_by_rows`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["SubtreeSums", "arc_flows", "csr_by_rows", "difference_rows", "forest_in_order",
           "label_sum", "spanning_forest", "unique_pairs"]


def difference_rows(c: sp.spmatrix) -> tuple[np.ndarray, np.ndarray] | None:
    """The edges of a matrix of difference rows.

    Parameters
    ----------
    c : scipy.sparse matrix, shape (m, n)
        Rows expected to be ``s_k (e_i - e_j)`` with ``s_k > 0``.

    Returns
    -------
    tuple of ndarray or None
        ``(i, j)``, shape (m,) each, with row ``k`` equal to ``s_k (e_{i_k} - e_{j_k})``;
        None if ``c`` has no rows or some row is not the difference of two entries.
    """
    c = sp.csr_matrix(c)
    c.sum_duplicates()
    if c.shape[0] == 0 or not np.all(np.diff(c.indptr) == 2):
        return None
    cols = c.indices.reshape(-1, 2)
    vals = c.data.reshape(-1, 2)
    if not np.allclose(vals[:, 0], -vals[:, 1], rtol=0, atol=0):
        return None
    first_pos = vals[:, 0] > 0
    i = np.where(first_pos, cols[:, 0], cols[:, 1])
    j = np.where(first_pos, cols[:, 1], cols[:, 0])
    return i, j


def unique_pairs(i: np.ndarray, j: np.ndarray, n: int) -> bool:
    """Whether no two edges join the same two nodes (in either order).

    Parameters
    ----------
    i, j : ndarray of int, shape (m,)
        The ends of the edges, nodes ``0, ..., n - 1``.
    n : int
        Number of nodes.

    Returns
    -------
    bool
        True if the ``m`` unordered pairs ``{i_k, j_k}`` are distinct.
    """
    keys = np.minimum(i, j).astype(np.int64) * n + np.maximum(i, j)
    return np.unique(keys).size == keys.size


def csr_by_rows(data: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                size: int) -> sp.csr_matrix:
    """A square CSR matrix from entries already grouped by row.

    Parameters
    ----------
    data : ndarray, shape (m,)
        Entry values.
    rows, cols : ndarray of int, shape (m,)
        Entry positions; ``rows`` nondecreasing, no position twice.
    size : int
        Number of rows and columns.

    Returns
    -------
    scipy.sparse.csr_matrix, shape (size, size)
        The matrix, built without sorting or summing duplicates.
    """
    indptr = np.zeros(size + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=size), out=indptr[1:])
    return sp.csr_matrix((data, cols, indptr), shape=(size, size))


def arc_flows(tails: np.ndarray, heads: np.ndarray, caps: np.ndarray, src: int,
              snk: int, size: int) -> tuple[int, np.ndarray]:
    """A maximum flow from ``src`` to ``snk`` and the net flow on each arc.

    Parameters
    ----------
    tails, heads : ndarray of int, shape (m,)
        Arc ``a`` runs from ``tails[a]`` to ``heads[a]``; no two arcs have the same
        ends.
    caps : ndarray of int, shape (m,)
        Integer capacities (they must fit in int32).
    src, snk : int
        Source and sink nodes.
    size : int
        Number of nodes.

    Returns
    -------
    value : int
        The maximum flow value.
    flows : ndarray of int64, shape (m,)
        The net flow on each arc (negative where the flow runs against it).
    """
    from scipy.sparse.csgraph import maximum_flow

    perm = np.argsort(tails, kind="stable")
    graph = csr_by_rows(caps[perm].astype(np.int32), tails[perm], heads[perm], size)
    res = maximum_flow(graph, src, snk)
    fm = res.flow.tocsr()
    fm.sort_indices()
    fkeys = np.repeat(np.arange(size, dtype=np.int64), np.diff(fm.indptr)) * size \
        + fm.indices                                      # ascending
    akeys = tails.astype(np.int64) * size + heads
    at = np.minimum(np.searchsorted(fkeys, akeys), fkeys.size - 1)
    return int(res.flow_value), np.where(fkeys[at] == akeys, fm.data[at], 0).astype(np.int64)


def label_sum(a: np.ndarray, labels: np.ndarray, k: int) -> np.ndarray:
    """Rows of ``a`` summed per component label.

    Parameters
    ----------
    a : ndarray, shape (n, ...)
        Values per node.
    labels : ndarray of int, shape (n,)
        Each node's component, ``0, ..., k - 1``.
    k : int
        Number of components.

    Returns
    -------
    ndarray, shape (k, ...)
        ``Pᵀ a`` for the 0/1 membership matrix ``P`` (n, k) of ``labels``.
    """
    order = np.argsort(labels, kind="stable")
    indptr = np.concatenate([[0], np.cumsum(np.bincount(labels, minlength=k))])
    return sp.csr_matrix((np.ones(labels.size), order, indptr), shape=(k, labels.size)) @ a


def spanning_forest(i: np.ndarray, j: np.ndarray, n: int) -> np.ndarray:
    """A spanning forest of the edges ``(i_k, j_k)``, taken greedily in the given order.

    Kruskal's rule on the given order, by union-find.

    Parameters
    ----------
    i, j : ndarray of int, shape (m,)
        The ends of the edges, nodes ``0, ..., n - 1``.
    n : int
        Number of nodes.

    Returns
    -------
    ndarray of int64
        Ascending indices of the edges kept: each joins two trees of the edges
        before it.
    """
    parent = np.arange(n)

    def root(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    keep = []
    for k, (a, b) in enumerate(zip(i.tolist(), j.tolist())):
        ra, rb = root(a), root(b)
        if ra != rb:
            parent[ra] = rb
            keep.append(k)
    return np.asarray(keep, dtype=np.int64)


def forest_in_order(i: np.ndarray, j: np.ndarray, n: int, unique: bool) -> np.ndarray:
    """The spanning forest of :func:`spanning_forest`, by a minimum spanning tree.

    With the edges' positions as weights, Kruskal's rule is a minimum spanning
    tree (scipy's, compiled) when no two edges join the same pair; otherwise
    :func:`spanning_forest` is used.

    Parameters
    ----------
    i, j : ndarray of int, shape (m,)
        The ends of the edges, nodes ``0, ..., n - 1``.
    n : int
        Number of nodes.
    unique : bool
        Whether no two edges join the same pair (:func:`unique_pairs`).

    Returns
    -------
    ndarray of int64
        Ascending indices of the edges of the forest, the same as
        :func:`spanning_forest`'s.
    """
    from scipy.sparse.csgraph import minimum_spanning_tree

    if not unique or i.size == 0:
        return spanning_forest(i, j, n)
    rank = np.arange(1, i.size + 1, dtype=float)
    tree = minimum_spanning_tree(sp.csr_matrix((rank, (i, j)), shape=(n, n)))
    return np.sort(tree.data.astype(np.int64) - 1)


class SubtreeSums:
    """Solve ``C_Tᵀ δ = e`` on a spanning forest ``T`` of difference rows by subtree sums.

    In a tree rooted anywhere, the row joining a node to its parent is the only row
    of ``T`` between the node's subtree and the rest, so ``±s_t δ_t`` is the sum of
    ``e`` over that subtree: one pass from the leaves up, instead of a sparse LU of
    the forest's edge Laplacian ``C_T C_Tᵀ``.

    Parameters
    ----------
    i, j : ndarray of int, shape (m,)
        The forest's rows are ``s_t (e_{i_t} - e_{j_t})``; no two join the same pair.
    s : ndarray, shape (m,)
        The rows' scales ``s_t > 0``.
    labels : ndarray of int, shape (n,)
        Each node's tree (its connected component in ``T``).
    """

    def __init__(self, i: np.ndarray, j: np.ndarray, s: np.ndarray,
                 labels: np.ndarray) -> None:
        from scipy.sparse.csgraph import breadth_first_order

        n = labels.size
        roots = np.unique(labels, return_index=True)[1]      # one node per tree
        tails = np.concatenate([i, np.full(roots.size, n)])
        heads = np.concatenate([j, roots])
        graph = sp.csr_matrix((np.ones(tails.size), (tails, heads)), shape=(n + 1, n + 1))
        order, pred = breadth_first_order(graph, n, directed=False, return_predecessors=True)
        self._n = n
        self._up = order[:0:-1].tolist()                     # leaves first, no virtual root
        self._parent = pred.tolist()
        child = order[1:]
        child = child[pred[child] != n]
        par = pred[child]
        keys = np.minimum(i, j).astype(np.int64) * n + np.maximum(i, j)
        sort = np.argsort(keys)
        at = sort[np.searchsorted(keys[sort], np.minimum(child, par).astype(np.int64) * n
                                  + np.maximum(child, par))]
        self._child = child                                  # the node below row at[k]
        self._row = at
        self._scale = np.where(i[at] == child, 1.0, -1.0) / s[at]
        self._m = i.size

    def solve(self, e: np.ndarray) -> np.ndarray:
        """The forest rows' ``δ`` with ``C_Tᵀ δ = e``.

        Parameters
        ----------
        e : ndarray, shape (n,)
            Right-hand side, summing to zero on each tree.

        Returns
        -------
        ndarray, shape (m,)
            ``δ``, ordered like the forest's rows.
        """
        acc = np.append(e, 0.0).tolist()
        parent = self._parent
        for v in self._up:
            acc[parent[v]] += acc[v]
        delta = np.empty(self._m)
        delta[self._row] = np.asarray(acc)[self._child] * self._scale
        return delta
