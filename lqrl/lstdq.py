"""LSTD-Q policy evaluation (the paper's eq. 5-6) and offline LSPI.

:class:`LSTDQ` holds ``Γ`` and ``z`` for the state-action basis. Because
``φ(x, a)`` is zero outside block ``a``, a transition touches only the rows of
its own action's block; :meth:`LSTDQ.add` accumulates a batch of transitions
with one matrix product per action.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from lqrl._validation import as_matrix, check_gamma, check_int, check_positive, fail
from lqrl.basis import StateActionBasis
from lqrl.errors import InvalidParameterError
from lqrl.policies import GreedyQPolicy

__all__ = ["LSTDQ", "OfflineLSPIResult", "action_indices", "offline_lspi"]


def action_indices(u: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Indices of logged inputs ``u`` (M, m) in the discrete action set.

    Every row must equal one of the actions exactly; nothing is quantized.
    """
    u2 = np.asarray(u, dtype=float)
    if u2.ndim == 1 and actions.shape[1] == 1:
        u2 = u2[:, None]
    if u2.ndim != 2 or u2.shape[1] != actions.shape[1]:
        raise InvalidParameterError(
            f"u: expected shape (M, {actions.shape[1]}), got shape {np.shape(u)}")
    match = np.all(u2[:, None, :] == actions[None, :, :], axis=2)
    bad = np.flatnonzero(~match.any(axis=1))
    if bad.size:
        raise fail("u", f"inputs from the discrete action set {actions.tolist()}",
                   f"{u2[bad[0]].tolist()} at row {int(bad[0])}")
    return np.argmax(match, axis=1)


class LSTDQ:
    """Accumulator of ``Γ θ = z``.

    Parameters
    ----------
    basis : StateActionBasis
    gamma : float
        Discount factor.
    regularization : float
        ``Γ`` starts as ``regularization · I`` (the paper's δ; 0 for eq. 6).
    """

    def __init__(self, basis: StateActionBasis, gamma: float, regularization: float = 0.0) -> None:
        self.basis = basis
        self.gamma = check_gamma(gamma)
        reg = check_positive("regularization", regularization, allow_zero=True)
        n = basis.size
        self.Gamma = reg * np.eye(n)
        self.z = np.zeros(n)
        self.n_transitions = 0
        self._lu = np.empty((n, n), order="F")    # LAPACK's work copy of Γ

    def add(self, phi: np.ndarray, a: np.ndarray, r: np.ndarray, phi_next: np.ndarray,
            a_next: np.ndarray) -> None:
        """Add transitions ``(x, a, r, x')`` with next-state actions ``a'`` (eq. 6).

        Parameters
        ----------
        phi, phi_next : ndarray, shape (M, N)
            State RBFs of ``x`` and ``x'``.
        a, a_next : ndarray of int, shape (M,)
            Action indices taken at ``x`` and chosen by the policy at ``x'``.
        r : ndarray, shape (M,)
            Rewards.
        """
        na, nb = self.basis.n_actions, self.basis.grid.size
        m = len(a)
        G = self.Gamma.reshape(na, nb, na * nb)
        z = self.z.reshape(na, nb)
        # rows grouped by action (stable: the order within an action is kept); each row
        # of w is φ(x) in its action's block minus γ φ(x') in the next action's block
        order = np.argsort(a, kind="stable")
        counts = np.bincount(a, minlength=na)
        p_all = phi[order]
        w = np.zeros((m, na, nb))
        w[np.arange(m), a[order]] = p_all
        w[np.arange(m), a_next[order]] -= self.gamma * phi_next[order]
        w = w.reshape(m, -1)
        r_all = r[order]
        start = 0
        for act in np.flatnonzero(counts):
            rows = slice(start, start + counts[act])
            p = p_all[rows]
            G[act] += p.T @ w[rows]
            z[act] += p.T @ r_all[rows]
            start += counts[act]
        self.n_transitions += len(a)

    def solve(self) -> np.ndarray:
        """``θ`` solving ``Γ θ = z`` (least squares if ``Γ`` is singular)."""
        # LAPACK's LU of Γ in a Fortran-ordered buffer kept for it (0.48 vs 0.59 ms for
        # numpy.linalg.solve at n = 243). Γ itself is factored, not Γᵀ, so the rows
        # δ·e_i of actions never taken give θ_i = 0 exactly, as numpy.linalg.solve did
        self._lu[...] = self.Gamma
        lu, piv, info = lapack.dgetrf(self._lu, overwrite_a=1)
        if info == 0:
            theta, info = lapack.dgetrs(lu, piv, self.z)
            if info == 0 and np.all(np.isfinite(theta)):
                return theta
        return np.linalg.lstsq(self.Gamma, self.z, rcond=None)[0]


@dataclass(frozen=True)
class OfflineLSPIResult:
    """Result of :func:`offline_lspi`: final ``theta``, its greedy ``policy``,
    the number of ``iterations`` and whether the parameters ``converged``."""

    theta: np.ndarray
    policy: GreedyQPolicy
    iterations: int
    converged: bool


def offline_lspi(
    basis: StateActionBasis,
    gamma: float,
    x: np.ndarray,
    u: np.ndarray,
    r: np.ndarray,
    x_next: np.ndarray,
    *,
    theta0: np.ndarray | None = None,
    max_iterations: int = 30,
    tol: float = 1e-6,
    regularization: float = 0.0,
    callback: Callable[[int, np.ndarray], None] | None = None,
) -> OfflineLSPIResult:
    """Offline LSPI (Lagoudakis & Parr 2003) on a batch of logged transitions.

    Each iteration evaluates the greedy policy of the previous ``θ`` with
    LSTD-Q over all transitions (eq. 5-6) and stops when ``θ`` changes by at
    most ``tol`` (max-norm, relative to ``max(1, |θ|)``).

    Parameters
    ----------
    basis : StateActionBasis
    gamma : float
    x, x_next : array_like, shape (M, D)
        States and next states.
    u : array_like, shape (M, m) or (M,)
        Applied inputs; each must be one of ``basis.actions``.
    r : array_like, shape (M,)
        Rewards.
    theta0 : array_like, optional
        Initial parameters (zeros: greedy = first action everywhere).
    max_iterations : int
    tol : float
    regularization : float
        Added to the diagonal of ``Γ``; 0 is the paper's eq. (6).
    callback : callable, optional
        Called as ``callback(iteration, theta)``.
    """
    d = basis.grid.ndim
    x = as_matrix("x", x, (None, d))
    x_next = as_matrix("x_next", x_next, (x.shape[0], d))
    r = as_matrix("r", np.ravel(r), (x.shape[0],))
    a = action_indices(u, basis.actions)
    if a.shape[0] != x.shape[0]:
        raise InvalidParameterError(f"u: expected {x.shape[0]} rows (one per transition), "
                                    f"got {a.shape[0]}")
    max_iterations = check_int("max_iterations", max_iterations, 1)
    tol = check_positive("tol", tol)
    theta = np.zeros(basis.size) if theta0 is None else as_matrix(
        "theta0", np.ravel(theta0), (basis.size,))
    phi, phi_next = basis.grid(x), basis.grid(x_next)
    converged = False
    it = 0
    for it in range(1, max_iterations + 1):
        a_next = np.argmax(basis.q_values(phi_next, theta), axis=1)
        acc = LSTDQ(basis, gamma, regularization)
        acc.add(phi, a, r, phi_next, a_next)
        new = acc.solve()
        change = np.max(np.abs(new - theta)) / max(1.0, np.max(np.abs(new)))
        theta = new
        if callback is not None:
            callback(it, theta)
        if change <= tol:
            converged = True
            break
    return OfflineLSPIResult(theta, GreedyQPolicy(basis, theta), it, converged)
