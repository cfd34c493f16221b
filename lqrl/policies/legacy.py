"""Policies: greedy in a Q-function, or an explicit monotone RBF policy.

Also the monotonicity constraints of the paper's eq. (10) and the ``policy.npz``
file format (:func:`save_policy`, :func:`load_policy`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from lqrl._validation import as_bounds, as_matrix, fail, read_npz
from lqrl.errors import InvalidParameterError, ResultsError
from lqrl.learning.basis import RBFGrid, StateActionBasis

__all__ = [
    "GreedyQPolicy",
    "MonotoneRBFPolicy",
    "constraint_count",
    "load_policy",
    "monotonicity_constraints",
    "nearest_action",
    "region_mask",
    "save_policy",
]


def _check_delta(delta: np.ndarray | list, ndim: int, name: str = "delta") -> np.ndarray:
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
    """
    d = _check_delta(delta, len(sizes))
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
    """
    if not (np.isfinite(margin) and margin >= 0):
        raise fail("margin", "a number of grid steps >= 0", margin)
    lo, hi = as_bounds("region", low, high, grid.ndim, names=("region low", "region high"))
    steps = (grid.high - grid.low) / (np.asarray(grid.sizes) - 1)
    axes = _region_axes(grid, (lo - margin * steps, hi + margin * steps))
    mask = axes[0]
    for a in axes[1:]:
        mask = np.logical_and.outer(mask, a)
    return mask.reshape(grid.sizes)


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
    d = _check_delta(delta, len(sizes))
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


def nearest_action(u: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Index of the nearest discrete action for each row of ``u`` (ties to the first)."""
    u2 = np.atleast_2d(u)
    dist = ((u2[:, None, :] - actions[None, :, :]) ** 2).sum(axis=2)
    return np.argmin(dist, axis=1)


class GreedyQPolicy:
    """``h(x) = argmax_a φ^T(x, a) θ`` over the discrete actions, ties to the first.

    Parameters
    ----------
    basis : StateActionBasis
    theta : array_like, shape (n,) or (n_actions, N)
    """

    kind = "greedy-q"

    def __init__(self, basis: StateActionBasis, theta: np.ndarray) -> None:
        self.basis = basis
        arr = np.asarray(theta, dtype=float)
        if arr.size != basis.size:
            raise InvalidParameterError(
                f"theta: expected {basis.size} parameters (shape ({basis.n_actions}, "
                f"{basis.grid.size})), got shape {arr.shape}")
        self.theta = as_matrix("theta", arr.reshape(basis.n_actions, basis.grid.size),
                               (basis.n_actions, basis.grid.size))

    def action_index(self, x: np.ndarray) -> np.ndarray:
        """Greedy action indices for states ``x`` (M, D)."""
        return np.argmax(self.basis.grid(np.atleast_2d(x)) @ self.theta.T, axis=1)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Greedy actions: shape (m,) for one state, (M, m) for M states."""
        u = self.basis.actions[self.action_index(x)]
        return u[0] if np.ndim(x) == 1 else u


class MonotoneRBFPolicy:
    """``h(x) = sat(φ^T(x) ϑ_j)`` per input ``j``, with RBF features.

    Parameters
    ----------
    grid : RBFGrid
        Policy basis.
    params : array_like, shape (ninputs, N)
        One parameter vector per input.
    input_low, input_high : array_like, shape (ninputs,)
        Saturation bounds of the action.
    actions : array_like, shape (n_actions, ninputs), optional
        Discrete actions for :meth:`action_index` (quantization while learning).
    """

    kind = "monotone-rbf"

    def __init__(self, grid: RBFGrid, params: np.ndarray, input_low: np.ndarray,
                 input_high: np.ndarray, actions: np.ndarray | None = None) -> None:
        self.grid = grid
        self.params = as_matrix("params", np.atleast_2d(params), (None, grid.size))
        m = self.params.shape[0]
        self.input_low, self.input_high = as_bounds("input bounds", input_low, input_high, m)
        self.actions = None if actions is None else as_matrix(
            "actions", np.reshape(actions, (-1, m)), (None, m))

    def raw(self, x: np.ndarray) -> np.ndarray:
        """Unsaturated ``φ^T(x) ϑ``, shape (M, m)."""
        return self.grid(np.atleast_2d(x)) @ self.params.T

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Saturated continuous actions: (m,) for one state, (M, m) for M states."""
        u = np.clip(self.raw(x), self.input_low, self.input_high)
        return u[0] if np.ndim(x) == 1 else u

    def action_index(self, x: np.ndarray) -> np.ndarray:
        """Index of the discrete action nearest to the saturated action."""
        if self.actions is None:
            raise InvalidParameterError("actions: expected discrete actions, got None")
        return nearest_action(self(np.atleast_2d(x)), self.actions)


Policy = GreedyQPolicy | MonotoneRBFPolicy


def save_policy(policy: Policy, path: str | os.PathLike, input_low: np.ndarray | None = None,
                input_high: np.ndarray | None = None) -> None:
    """Write ``policy`` to ``path`` in the ``policy.npz`` format.

    Keys: ``kind``, ``low``, ``high``, ``sizes``, ``widths`` (the RBF grid),
    ``params`` (``(ninputs, N)`` ϑ for ``monotone-rbf``, ``(n_actions, N)`` θ for
    ``greedy-q``; flat grid index in C order, ``i_1`` slowest), ``actions``
    (``(n_actions, ninputs)``), ``input_low``, ``input_high``.
    """
    if isinstance(policy, MonotoneRBFPolicy):
        grid, params, actions = policy.grid, policy.params, policy.actions
        ilo, ihi = policy.input_low, policy.input_high
    else:
        grid, params, actions = policy.basis.grid, policy.theta, policy.basis.actions
        if input_low is None or input_high is None:
            raise fail("input_low/input_high", "input bounds for a greedy-q policy", None)
        ilo, ihi = np.atleast_1d(input_low), np.atleast_1d(input_high)
    np.savez(
        Path(path), kind=np.array(policy.kind), low=grid.low, high=grid.high,
        sizes=np.array(grid.sizes), widths=grid.widths, params=params,
        actions=np.empty((0, params.shape[0])) if actions is None else actions,
        input_low=np.asarray(ilo, dtype=float), input_high=np.asarray(ihi, dtype=float),
    )


def load_policy(path: str | os.PathLike) -> Policy:
    """Read a ``policy.npz`` written by :func:`save_policy` (or ``lqrl train``).

    Returns a callable policy: ``policy(x)`` gives the action for a state ``x``.
    """
    p = Path(path)
    data = read_npz(p, "path", "policy.npz")
    need = {"kind", "low", "high", "sizes", "widths", "params", "actions", "input_low",
            "input_high"}
    if missing := sorted(need - data.keys()):
        raise ResultsError(f"{p}: missing keys {missing}")
    grid = RBFGrid(data["low"], data["high"], [int(s) for s in data["sizes"]], data["widths"])
    kind = str(data["kind"])
    if kind == MonotoneRBFPolicy.kind:
        acts = data["actions"] if data["actions"].size else None
        return MonotoneRBFPolicy(grid, data["params"], data["input_low"], data["input_high"],
                                 acts)
    if kind == GreedyQPolicy.kind:
        return GreedyQPolicy(StateActionBasis(grid, data["actions"]), data["params"])
    raise ResultsError(f"{p}: kind must be 'monotone-rbf' or 'greedy-q', got {kind!r}")
