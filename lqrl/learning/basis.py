"""Normalized, axis-aligned Gaussian RBF grids and the state-action basis.

The RBF at grid index ``(i_1, ..., i_D)`` is
``exp(-Σ_d ((x_d - c_{i_d, d}) / b_d)²)``, normalized so that all RBFs sum to 1
at every state. Centres lie on an equidistant grid whose first and last points
are the bounds; the width ``b_d`` is the grid step along ``d`` (the paper's
choice, Sec. IV-B).

Because the Gaussians are products over the dimensions, the normalized RBF
vector is the Kronecker product of per-dimension normalized 1-D vectors; the
evaluation uses that identity, which is exact and costs ``Σ N_d`` exponentials
per state instead of ``Π N_d``. Flat indices are in C order over the grid
indices (``i_1`` varies slowest), as :func:`numpy.ravel_multi_index`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lqrl._validation import as_bounds, as_matrix, check_periodic, check_sizes, fail

__all__ = ["RBFGrid", "StateActionBasis"]


class RBFGrid:
    """A D-dimensional grid of normalized RBFs.

    Parameters
    ----------
    low, high : array_like, shape (D,)
        Bounds of the state box; the first and last centres along each
        dimension lie on them.
    sizes : sequence of int, length D
        Grid sizes ``(N_1, ..., N_D)``, each at least 2.
    widths : array_like, shape (D,), optional
        RBF widths ``b_d``; default the grid steps.
    periodic : sequence of bool, optional
        Per dimension: True for a periodic state (an angle on ``[low, high)``).
        Its ``N_d`` centres are spread evenly round the circle (``low + i
        (high - low) / N_d``, none at ``high``, which is ``low``) and the
        distance to a centre is taken the short way round.
    """

    def __init__(
        self,
        low: Sequence[float] | np.ndarray,
        high: Sequence[float] | np.ndarray,
        sizes: Sequence[int],
        widths: Sequence[float] | np.ndarray | None = None,
        periodic: Sequence[bool] | None = None,
    ) -> None:
        self.low, self.high = as_bounds("RBF grid bounds", low, high, names=("low", "high"))
        self.sizes = check_sizes("sizes", sizes, self.low.size)
        self.periodic = check_periodic("periodic", periodic, self.low.size, per="dimension")
        n_arr = np.asarray(self.sizes)
        self.periods = np.where(self.periodic, self.high - self.low, 0.0)
        self.centers_1d = [lo + (hi - lo) * np.arange(n) / n if per else np.linspace(lo, hi, n)
                           for lo, hi, n, per in zip(self.low, self.high, self.sizes,
                                                     self.periodic)]
        steps = (self.high - self.low) / np.where(self.periodic, n_arr, n_arr - 1)
        if widths is None:
            self.widths = steps
        else:
            self.widths = as_matrix("widths", widths, (self.low.size,))
            if np.any(self.widths <= 0):
                raise fail("widths", "positive RBF widths", self.widths)
        for arr in (self.low, self.high, self.widths, self.periods, *self.centers_1d):
            arr.setflags(write=False)
        # the flat entries of periodic dimensions and their periods (contract's wrap)
        per_all = np.repeat(self.periods, self.sizes)
        self._wrap_at = np.flatnonzero(per_all > 0)
        self._wrap_period = per_all[self._wrap_at]
        # flat layout of all 1-D centres, for the single-state fast path
        self._dim_of = np.repeat(np.arange(self.ndim), self.sizes)
        self._c_all = np.concatenate(self.centers_1d)
        self._iw_all = np.repeat(1.0 / self.widths, self.sizes)
        self._offsets = np.concatenate([[0], np.cumsum(self.sizes)])
        self._slices = [slice(int(a), int(b)) for a, b in
                        zip(self._offsets[:-1], self._offsets[1:])]

    @property
    def ndim(self) -> int:
        """Number of state dimensions D."""
        return len(self.sizes)

    @property
    def size(self) -> int:
        """Number of RBFs ``N = Π N_d``."""
        return int(np.prod(self.sizes))

    def centers(self) -> np.ndarray:
        """All centres, shape (N, D), in flat-index order."""
        mesh = np.meshgrid(*self.centers_1d, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)

    def factors(self, x: np.ndarray) -> list[np.ndarray]:
        """Per-dimension normalized 1-D RBF values, a list of (M, N_d) arrays."""
        out = []
        for d in range(self.ndim):
            diff = x[:, d, None] - self.centers_1d[d]
            if self.periodic[d]:
                diff = diff - self.periods[d] * np.floor(diff / self.periods[d] + 0.5)
            e = (diff / self.widths[d]) ** 2
            g = np.exp(e.min(axis=1, keepdims=True) - e)  # shift: no underflow far away
            out.append(g / g.sum(axis=1, keepdims=True))
        return out

    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(centers, inv_widths, offsets, periods)``: every 1-D centre and inverse
        width, the centres of dimension ``d`` at ``offsets[d]:offsets[d + 1]``, and
        each dimension's period (0 if not periodic) -- the layout
        :func:`lqrl.learning.kernels.rbf_vector` reads."""
        return self._c_all, self._iw_all, self._offsets, self.periods

    def augment(self, params: np.ndarray) -> np.ndarray:
        """``params`` (P, N) as the grid tensor (P + 1, N_1, ..., N_D) that
        :meth:`contract` takes: a last slice of ones yields the normalizer."""
        out = np.ones((params.shape[0] + 1, self.size))
        out[:-1] = params
        return out.reshape(params.shape[0] + 1, *self.sizes)

    def contract(self, x: np.ndarray, tensor: np.ndarray) -> np.ndarray:
        """Parameters contracted with the normalized RBF vector of one state.

        Equal to ``params @ self(x)`` for ``tensor = self.augment(params)``, but
        without forming the ``N``-vector: each grid axis is contracted with its
        unnormalized 1-D factor in turn, and the last (all-ones) slice gives the
        normalizer ``Σ_i φ_i(x)`` in the same products. This is the per-step
        path of the learners.

        Parameters
        ----------
        x : ndarray, shape (D,)
        tensor : ndarray, shape (P + 1, N_1, ..., N_D)
            From :meth:`augment`.

        Returns
        -------
        ndarray, shape (P,)
        """
        e = x[self._dim_of] - self._c_all
        if self._wrap_at.size:
            w, per = self._wrap_at, self._wrap_period
            e[w] -= per * np.floor(e[w] / per + 0.5)
        e *= self._iw_all
        e *= e
        np.negative(e, out=e)
        g = np.exp(e, out=e)
        out = tensor
        for sl in reversed(self._slices):
            out = out @ g[sl]
        if not out[-1] > 0.0:  # far outside the grid: the shifted, robust factors
            f = self.factors(x[None, :])
            g = np.concatenate([fd[0] for fd in f])
            out = tensor
            for sl in reversed(self._slices):
                out = out @ g[sl]
        return out[:-1] / out[-1]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Normalized RBF values.

        Parameters
        ----------
        x : array_like, shape (D,) or (M, D)

        Returns
        -------
        ndarray, shape (N,) or (M, N)
        """
        x = np.asarray(x, dtype=float)
        single = x.ndim == 1
        xs = np.atleast_2d(x)
        if xs.ndim != 2 or xs.shape[1] != self.ndim:
            raise fail("x", f"states of shape (M, {self.ndim})", f"shape {x.shape}")
        if not np.isfinite(xs).all():
            raise fail("x", "finite states", xs)
        f = self.factors(xs)
        phi = f[0]
        for g in f[1:]:
            phi = (phi[:, :, None] * g[:, None, :]).reshape(xs.shape[0], -1)
        return phi[0] if single else phi

    def __repr__(self) -> str:
        return f"RBFGrid(sizes={self.sizes}, low={self.low.tolist()}, high={self.high.tolist()})"


class StateActionBasis:
    """State RBFs replicated for every discrete action (the paper's ``φ(x, u)``).

    ``φ(x, a)`` is zero except in block ``a``, where it equals the state RBF
    vector: ``n = n_actions · N`` basis functions (243 for 9×9 RBFs and 3
    actions).

    Parameters
    ----------
    grid : RBFGrid
        The state basis.
    actions : array_like, shape (n_actions, ninputs)
        The discrete actions.
    """

    def __init__(self, grid: RBFGrid, actions: np.ndarray) -> None:
        self.grid = grid
        acts = np.asarray(actions, dtype=float)
        if acts.ndim == 1:
            acts = acts[:, None]
        if acts.ndim != 2 or acts.shape[0] < 1:
            raise fail("actions", "an (n_actions, ninputs) array", f"shape {acts.shape}")
        self.actions = acts

    @property
    def n_actions(self) -> int:
        """Number of discrete actions."""
        return int(self.actions.shape[0])

    @property
    def size(self) -> int:
        """Number of state-action basis functions ``n``."""
        return self.n_actions * self.grid.size

    def __call__(self, x: np.ndarray, action_index: np.ndarray | int) -> np.ndarray:
        """Dense ``φ(x, a)``: shape (n,) for one state, (M, n) for M states."""
        phi = self.grid(x)
        single = phi.ndim == 1
        phi2 = np.atleast_2d(phi)
        idx = np.broadcast_to(np.asarray(action_index, dtype=int), (phi2.shape[0],))
        if np.any((idx < 0) | (idx >= self.n_actions)):
            raise fail("action_index", f"indices in [0, {self.n_actions})", idx)
        out = np.zeros((phi2.shape[0], self.n_actions, self.grid.size))
        out[np.arange(phi2.shape[0]), idx] = phi2
        out = out.reshape(phi2.shape[0], -1)
        return out[0] if single else out

    def q_values(self, phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Q-values of all actions, ``(M, n_actions)``, from state RBFs ``phi`` (M, N)."""
        return phi @ np.reshape(theta, (self.n_actions, self.grid.size)).T
