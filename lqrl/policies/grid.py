"""A uniform grid over a state box and multilinear interpolation on it.

Along a non-periodic state the ``N_d`` nodes are ``linspace(low, high, N_d)``;
a value between two nodes is the linear blend of theirs, and a state outside
the box takes the value at the nearest point of the box (the box is where the
plant keeps its state). Along a periodic state (an angle on ``[low, high)``)
the ``N_d`` nodes are ``low + i (high - low) / N_d`` and the last node blends
with the first, round the circle. In ``D`` dimensions a state's value is the
weighted sum over the ``2^D`` corners of its cell, with the product of the
per-dimension weights: multilinear interpolation, exact for functions that
are affine along each axis. Flat node indices are in C order (the first state
slowest), as :func:`numpy.ravel_multi_index`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lqrl._validation import as_bounds, check_periodic, check_sizes

__all__ = ["StateGrid"]


class StateGrid:
    """A uniform grid of nodes over a state box, with multilinear interpolation.

    Parameters
    ----------
    low, high : array_like, shape (D,)
        The state box.
    sizes : sequence of int, length D
        Nodes per state (each at least 2).
    periodic : sequence of bool, optional
        Per state: True for a periodic state on ``[low, high)`` (wrapped), False
        (default) for one saturated to ``[low, high]``.

    Attributes
    ----------
    low, high : ndarray, shape (D,)
    sizes : tuple of int
    periodic : tuple of bool
    periods : ndarray, shape (D,)
        ``high - low`` for a periodic state, 0 for the others.
    widths : ndarray, shape (D,)
        The grid step per state.
    centers_1d : list of ndarray
        The node coordinates per state (the name the exporters read).
    """

    def __init__(self, low: Sequence[float] | np.ndarray, high: Sequence[float] | np.ndarray,
                 sizes: Sequence[int], periodic: Sequence[bool] | None = None) -> None:
        self.low, self.high = as_bounds("grid bounds", low, high, names=("low", "high"))
        self.sizes = check_sizes("sizes", sizes, self.low.size)
        self.periodic = check_periodic("periodic", periodic, self.low.size, per="state")
        n = np.asarray(self.sizes)
        per = np.array(self.periodic)
        self.periods = np.where(per, self.high - self.low, 0.0)
        self.widths = (self.high - self.low) / np.where(per, n, n - 1)
        # linspace puts the last node of a bounded axis exactly on its upper bound
        # (lo + w·(N-1) can lie above it by rounding, where a plant refuses to reset)
        self.centers_1d = [lo + w * np.arange(s) if wrap else np.linspace(lo, hi, s)
                           for lo, hi, w, s, wrap in
                           zip(self.low, self.high, self.widths, self.sizes, self.periodic)]
        for arr in (self.low, self.high, self.widths, self.periods, *self.centers_1d):
            arr.setflags(write=False)
        self._strides = np.array([int(np.prod(self.sizes[d + 1:])) for d in range(self.ndim)],
                                 dtype=np.int64)

    @property
    def ndim(self) -> int:
        """Number of states D."""
        return len(self.sizes)

    @property
    def size(self) -> int:
        """Number of nodes ``Π N_d``."""
        return int(np.prod(self.sizes))

    @property
    def n_corners(self) -> int:
        """Nodes a state's value blends: ``2^D``."""
        return 1 << self.ndim

    def nodes(self) -> np.ndarray:
        """Every node, shape (size, D), in flat-index order."""
        mesh = np.meshgrid(*self.centers_1d, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)

    def cells(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per state and dimension the lower node of the cell and the weight of the upper.

        Parameters
        ----------
        x : ndarray, shape (M, D)

        Returns
        -------
        lower : ndarray of int64, shape (M, D)
        frac : ndarray, shape (M, D)
            In ``[0, 1]``; the upper node along ``d`` is ``lower + 1``, taken modulo
            ``N_d`` along a periodic state.
        """
        x = np.asarray(x, dtype=float).reshape(-1, self.ndim)
        lower = np.empty(x.shape, dtype=np.int64)
        frac = np.empty(x.shape)
        for d in range(self.ndim):
            t = (x[:, d] - self.low[d]) / self.widths[d]
            size = self.sizes[d]
            if self.periodic[d]:
                t = np.mod(t, size)
                i = np.minimum(np.floor(t), size - 1)
            else:
                t = np.clip(t, 0.0, size - 1)
                i = np.minimum(np.floor(t), size - 2)
            lower[:, d] = i
            frac[:, d] = np.clip(t - i, 0.0, 1.0)
        return lower, frac

    def weights(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flat node indices and weights of the multilinear interpolation at states ``x``.

        Parameters
        ----------
        x : ndarray, shape (M, D)

        Returns
        -------
        index : ndarray of int64, shape (M, 2^D)
        weight : ndarray, shape (M, 2^D)
            Non-negative, summing to 1 per state; ``value(x) = Σ_k weight[:, k]
            values[index[:, k]]``.
        """
        lower, frac = self.cells(x)
        m = lower.shape[0]
        index = np.zeros((m, 1), dtype=np.int64)
        weight = np.ones((m, 1))
        for d in range(self.ndim):        # corners in product order: first state slowest
            upper = lower[:, d] + 1
            if self.periodic[d]:
                upper = np.where(upper >= self.sizes[d], 0, upper)
            nodes = np.stack([lower[:, d], upper], axis=1) * self._strides[d]
            w = np.stack([1.0 - frac[:, d], frac[:, d]], axis=1)
            index = (index[:, :, None] + nodes[:, None, :]).reshape(m, -1)
            weight = (weight[:, :, None] * w[:, None, :]).reshape(m, -1)
        return index, weight

    def interpolate(self, values: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Multilinear interpolation of node ``values`` (size,) or (size, P) at ``x`` (M, D).

        Returns shape (M,) or (M, P).
        """
        index, weight = self.weights(x)
        v = np.asarray(values, dtype=float)
        if v.ndim == 1:
            return np.einsum("mk,mk->m", weight, v[index])
        return np.einsum("mk,mkp->mp", weight, v[index])

    def coarser(self) -> StateGrid:
        """The grid of about half the resolution: ``(N_d + 1) // 2`` nodes per state
        (every other node of an odd-sized non-periodic axis), at least 2."""
        sizes = [max(2, (s + 1) // 2) for s in self.sizes]
        return StateGrid(self.low, self.high, sizes, self.periodic)

    def describe(self) -> str:
        """E.g. ``"301 x 301 nodes (angle periodic)"`` without names: ``"301 x 301 nodes"``."""
        per = [str(d + 1) for d, p in enumerate(self.periodic) if p]
        tail = f" (state {', '.join(per)} periodic)" if per else ""
        return " x ".join(map(str, self.sizes)) + " nodes" + tail
