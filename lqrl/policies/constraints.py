"""The monotonicity constraints of the paper's eq. (10), everywhere or in a region.

``C @ vartheta <= 0`` orders the parameters of neighbouring RBF centres along
every state dimension whose direction ``delta_mon`` is non-zero.

Along a periodic state (an angle) the grid's first and last centres are
neighbours across the wrap, and no policy can be monotone all round a circle:
:func:`check_periodic_monotonicity` refuses a constrained set that spans the
wrap, and :func:`region_mask` measures a region's margin the short way round.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from lqrl._validation import as_bounds, fail
from lqrl.errors import InvalidParameterError
from lqrl.learning.basis import RBFGrid

__all__ = ["check_delta", "check_periodic_monotonicity", "constraint_count",
           "monotonicity_constraints", "region_mask"]


def check_delta(delta: np.ndarray | list, ndim: int, name: str = "delta") -> np.ndarray:
    """``delta`` as an integer (ninputs, ndim) array of monotonicity directions.

    Parameters
    ----------
    delta : array_like, shape (ninputs, ndim) or (ndim,)
        Entries in {-1, 0, +1}.
    ndim : int
        The number of state dimensions.
    name : str
        The parameter named in an error.

    Returns
    -------
    ndarray of int, shape (ninputs, ndim)
    """
    d = np.atleast_2d(np.asarray(delta))
    if d.dtype == bool:
        raise fail(name, "integer entries in {-1, 0, +1}", d)
    if d.ndim != 2 or d.shape[1] != ndim:
        raise InvalidParameterError(
            f"{name}: expected shape (ninputs, {ndim}) or ({ndim},), got shape {np.shape(delta)}")
    if not np.all(np.isin(d, (-1, 0, 1))):
        raise fail(name, "entries in {-1, 0, +1}", d)
    return d.astype(int)


def constraint_count(sizes: tuple[int, ...], delta: np.ndarray | list,
                     region: tuple[np.ndarray, np.ndarray] | None = None,
                     grid: RBFGrid | None = None) -> int:
    """The paper's count ``Σ_d (N_d - 1) Π_{d' ≠ d} N_d'`` over dimensions with δ_d ≠ 0,
    summed over the inputs (rows of ``delta``).

    With a ``region`` (a sub-box, needs the ``grid``), ``N_d`` is the number of
    centres inside the region along ``d``: the same formula on the sub-grid.

    Parameters
    ----------
    sizes : tuple of int
        RBF grid sizes.
    delta : array_like, shape (ninputs, D)
        Monotonicity directions.
    region : (low, high), optional
        A sub-box the constraints are limited to.
    grid : RBFGrid, optional
        The grid (needed with ``region``).

    """
    d = check_delta(delta, len(sizes))
    if region is not None:
        if grid is None:
            raise fail("grid", "the RBFGrid whose centres the region selects", None)
        sizes = tuple(int(m.sum()) for m in _region_axes(grid, region))
    n = int(np.prod(sizes))
    per_dim = np.array([(s - 1) * n // s if s else 0 for s in sizes])
    return int(np.sum((d != 0) * per_dim))


def _region_axes(grid: RBFGrid, region: tuple[np.ndarray, np.ndarray]) -> list[np.ndarray]:
    """Per axis, which 1-D centres lie inside the box ``region = (low, high)``."""
    lo = np.asarray(region[0], dtype=float)
    hi = np.asarray(region[1], dtype=float)
    if lo.shape != (grid.ndim,) or hi.shape != (grid.ndim,):
        raise fail("region", f"(low, high) vectors of length {grid.ndim}", region)
    return [(c >= l_) & (c <= h_) for c, l_, h_ in zip(grid.centers_1d, lo, hi)]


def region_mask(grid: RBFGrid, low: np.ndarray, high: np.ndarray,
                margin: float = 0.0) -> np.ndarray:
    """Boolean array of shape ``grid.sizes``: the RBF centres inside ``[low, high]``
    widened by ``margin`` grid steps on every side.

    Every RBF influences the policy everywhere, so constraining only the
    centres inside a region leaves the policy near the region's border under
    the influence of unconstrained parameters outside it. A margin of a few
    grid steps makes that influence negligible: for 13×13 RBFs and random
    targets, the largest increase of a decreasing policy inside the region
    measured 0.13 (margin 1), 3e-3 (margin 2) and 7e-6 (margin 3) for actions
    of magnitude 10.

    Along a periodic dimension of ``grid`` the grid step is the period over
    ``N_d`` and the widened interval wraps round: a margin that reaches past
    ``low`` takes in the centres just below ``high`` (its neighbours across the
    wrap), as the RBFs themselves do.

    Parameters
    ----------
    grid : RBFGrid
        The policy's grid.
    low, high : array_like, shape (D,)
        The region's box.
    margin : float
        Grid steps added on every side.

    """
    if not (np.isfinite(margin) and margin >= 0):
        raise fail("margin", "a number of grid steps >= 0", margin)
    lo, hi = as_bounds("region", low, high, grid.ndim, names=("region low", "region high"))
    sizes = np.asarray(grid.sizes)
    periodic = np.asarray(grid.periodic)
    steps = (grid.high - grid.low) / np.where(periodic, sizes, sizes - 1)
    wide_lo, wide_hi = lo - margin * steps, hi + margin * steps
    axes = _region_axes(grid, (wide_lo, wide_hi))
    for d in np.flatnonzero(periodic):
        period = grid.periods[d]
        span = wide_hi[d] - wide_lo[d]
        offset = np.mod(grid.centers_1d[d] - wide_lo[d], period)
        axes[d] = np.ones(sizes[d], dtype=bool) if span >= period else offset <= span
    mask = axes[0]
    for a in axes[1:]:
        mask = np.logical_and.outer(mask, a)
    return mask.reshape(grid.sizes)


def check_periodic_monotonicity(grid: RBFGrid, delta: np.ndarray | list,
                                inside: np.ndarray | None = None,
                                name: str = "delta_mon",
                                state_names: list[str] | None = None) -> None:
    """Refuse monotonicity along a periodic dimension whose constrained centres span the wrap.

    The constraints of eq. (10) order the centres ``0, 1, ..., N_d - 1`` along
    ``d``; on a periodic dimension centre ``N_d - 1`` is also the neighbour of
    centre ``0`` across the wrap, where an ordered ``ϑ`` jumps back and the RBF
    policy, which blends the two, is not monotone. So along a periodic
    dimension with ``δ_d ≠ 0`` the constrained centres (those of ``inside``,
    all without it) must leave out the first or the last centre: a region
    that excludes the wrap.

    Parameters
    ----------
    grid : RBFGrid
    delta : array_like, shape (ninputs, D) or (D,)
    inside : ndarray of bool, shape ``grid.sizes``, optional
        The constrained centres (:func:`region_mask`); None: all.
    name : str
        The name of ``delta`` in the message.
    state_names : list of str, optional
        Names of the states, for the message.

    Raises
    ------
    InvalidParameterError
        Naming the periodic state and the remedies.
    """
    d = check_delta(delta, grid.ndim, name)
    for dim in np.flatnonzero(np.asarray(grid.periodic)):
        if not np.any(d[:, dim]):
            continue
        if inside is None:
            along = np.ones(grid.sizes[dim], dtype=bool)
        else:
            along = np.asarray(inside, dtype=bool).any(
                axis=tuple(k for k in range(grid.ndim) if k != dim))
        if along[0] and along[-1]:
            label = (f"state {dim} ({state_names[dim]!r})" if state_names
                     and dim < len(state_names) else f"state {dim}")
            where = "the whole box" if inside is None else "a region that spans the wrap"
            raise InvalidParameterError(
                f"{name}: expected no monotonicity along the periodic {label} unless a region "
                f"excludes its wrap at {grid.low[dim]:.6g} ≡ {grid.high[dim]:.6g} (a policy "
                f"cannot be monotone round a circle), got direction {d[:, dim].tolist()} "
                f"imposed on {where}; give a region (LSPIConfig region=(low, high), widened "
                f"by region_margin grid steps) that leaves out the centres next to the wrap, "
                f"or set {name}[:, {dim}] = 0")


def monotonicity_constraints(sizes: tuple[int, ...], delta: np.ndarray | list,
                             inside: np.ndarray | None = None) -> sp.csr_matrix:
    """Sparse ``C`` such that ``C @ vartheta <= 0`` is the ordering of eq. (10).

    Parameters
    ----------
    sizes : tuple of int
        Grid sizes ``(N_1, ..., N_D)``.
    delta : array_like, shape (ninputs, D) or (D,)
        Monotonicity direction per input and state dimension: +1 increasing,
        -1 decreasing, 0 no constraint along that dimension.
    inside : ndarray of bool, shape ``sizes``, optional
        Regional monotonicity (the paper's conclusion): only neighbour pairs
        whose two grid points are both ``True`` are constrained, e.g.
        ``region_mask(grid, low, high)``.

    Returns
    -------
    scipy.sparse.csr_matrix, shape (constraint_count(sizes, delta), ninputs * N)
        Row ``δ_d (ϑ_i - ϑ_{i+e_d}) <= 0`` for each grid neighbour pair along
        ``d``; the variable vector stacks the inputs' parameter vectors
        (``vartheta.reshape(-1)`` of an ``(ninputs, N)`` array).
    """
    d = check_delta(delta, len(sizes))
    n = int(np.prod(sizes))
    idx = np.arange(n).reshape(sizes)
    if inside is not None:
        inside = np.asarray(inside)
        if inside.shape != tuple(sizes) or inside.dtype != bool:
            raise fail("inside", f"a boolean array of shape {tuple(sizes)}",
                       f"{inside.dtype} array of shape {inside.shape}")
    rows, cols, vals = [], [], []
    r0 = 0
    for j in range(d.shape[0]):
        for dim, sign in enumerate(d[j]):
            if sign == 0:
                continue
            lo = np.take(idx, np.arange(sizes[dim] - 1), axis=dim).ravel()
            hi = np.take(idx, np.arange(1, sizes[dim]), axis=dim).ravel()
            if inside is not None:
                keep = inside.ravel()[lo] & inside.ravel()[hi]
                lo, hi = lo[keep], hi[keep]
            r = r0 + np.arange(lo.size)
            rows += [r, r]
            cols += [j * n + lo, j * n + hi]
            vals += [np.full(lo.size, float(sign)), np.full(lo.size, -float(sign))]
            r0 += lo.size
    if r0 == 0:
        return sp.csr_matrix((0, d.shape[0] * n))
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(r0, d.shape[0] * n),
    )
