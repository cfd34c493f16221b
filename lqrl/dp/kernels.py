"""The Bellman sweeps of value iteration on a transition table, compiled with numba.

:func:`greedy_sweep` is one full backup ``V ← max_l [ρ(s, l) + γ Σ_k w V(i_k)]``
over every node and level (ties to the first level), returning the largest
change; :func:`evaluate` makes Gauss-Seidel sweeps of one fixed choice of
levels in place (the evaluation step of modified policy iteration), each a
forty-times cheaper pass over one level per node. Compiled once per machine
and cached where :mod:`lqrl.learning.kernels` caches its own.
"""

from __future__ import annotations

import lqrl._numba_cache  # noqa: F401  (first: points numba's cache, see there)

# isort: split
import numba
import numpy as np

__all__ = ["evaluate", "greedy_sweep"]


@numba.njit(cache=True, nogil=True)
def greedy_sweep(index: np.ndarray, weight: np.ndarray, reward: np.ndarray, gamma: float,
                 v: np.ndarray, v_new: np.ndarray, choice: np.ndarray) -> float:
    """``v_new = T v`` and the greedy level per node into ``choice``; returns ``max |T v - v|``."""
    n, n_levels, k = index.shape
    change = 0.0
    for s in range(n):
        best = -np.inf
        arg = 0
        for lv in range(n_levels):
            acc = 0.0
            for c in range(k):
                acc += weight[s, lv, c] * v[index[s, lv, c]]
            q = reward[s, lv] + gamma * acc
            if q > best:
                best = q
                arg = lv
        v_new[s] = best
        choice[s] = arg
        d = abs(best - v[s])
        if d > change:
            change = d
    return change


@numba.njit(cache=True, nogil=True)
def evaluate(index: np.ndarray, weight: np.ndarray, reward: np.ndarray, gamma: float,
             choice: np.ndarray, v: np.ndarray, sweeps: int, tol: float) -> tuple[int, float]:
    """Up to ``sweeps`` in-place Gauss-Seidel sweeps of ``v ← ρ_π + γ P_π v`` for the levels
    ``choice``, stopping once a sweep changes no node by ``tol`` or more; returns the sweeps
    made and the last change."""
    n, _, k = index.shape
    idx = np.empty((n, k), dtype=index.dtype)       # the chosen rows, contiguous
    w = np.empty((n, k))
    r = np.empty(n)
    for s in range(n):
        lv = choice[s]
        r[s] = reward[s, lv]
        for c in range(k):
            idx[s, c] = index[s, lv, c]
            w[s, c] = weight[s, lv, c]
    change = 0.0
    for it in range(sweeps):
        change = 0.0
        for s in range(n):
            acc = 0.0
            for c in range(k):
                acc += w[s, c] * v[idx[s, c]]
            x = r[s] + gamma * acc
            d = abs(x - v[s])
            if d > change:
                change = d
            v[s] = x
        if change < tol:
            return it + 1, change
    return sweeps, change
