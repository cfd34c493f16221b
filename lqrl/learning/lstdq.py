"""LSTD-Q policy evaluation (the paper's eq. 5-6) and offline LSPI.

:class:`LSTDQ` holds ``Γ`` and ``z`` for the state-action basis. Because
``φ(x, a)`` is zero outside block ``a``, a transition touches only the rows of
its own action's block; :meth:`LSTDQ.add` accumulates a batch of transitions
with one matrix product per action.

Above :data:`ITERATIVE_SIZE` unknowns (e.g. the cart-pole's 1,875) a solve
does not factor ``Γ`` afresh: between two solves ``Γ`` changes by ``U Vᵀ``,
the outer products of the new transitions (column ``k`` of ``U`` is ``φ(x_k)``
in its action's block, of ``V`` the row of eq. 6, nonzero in the blocks of
the action taken and the next action), so :class:`LSTDQ` keeps ``G = Γ⁻¹``
and updates it with the Woodbury identity
``G ← G - G U (I + Vᵀ G U)⁻¹ Vᵀ G`` (``O(n² k)`` for ``k`` new transitions:
the products with ``U`` and ``Vᵀ`` over their nonzero blocks only, the
rank-``k`` update of ``G`` one in-place GEMM), then ``θ = G z``, refined once
if needed. The solution is accepted only if its residual ``‖Γθ - z‖`` is
below :data:`ITERATIVE_RTOL` ``· ‖z‖`` on the current ``Γ``, which is
accumulated exactly; otherwise, every :data:`REFACTOR_EVERY` solves (to bound
the drift of ``G``), and when more than ``n / 4`` transitions arrived since
the last solve, ``G`` is computed afresh from an LU factorization of ``Γ``.
While ``Γ`` is still diagonal (before the first transition: the
regularization and a diagonal prior) ``G`` is its exact inverse, so the
first solve of a run is an update too. On these problems the accumulation
adds each action's rows of ``Γ`` by one in-place GEMM. Smaller problems (the
DC motor's 243, the two-inertia drive's 375) always take the direct LU solve
and one numpy product per action.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg import blas, lapack

from lqrl._validation import as_matrix, check_gamma, check_int, check_positive, fail
from lqrl.errors import InvalidParameterError
from lqrl.learning.basis import StateActionBasis
from lqrl.policies.greedy import GreedyQPolicy

__all__ = ["ITERATIVE_RTOL", "ITERATIVE_SIZE", "LSTDQ", "REFACTOR_EVERY",
           "OfflineLSPIResult", "action_indices", "offline_lspi"]

#: Problems with more Q-function basis functions than this keep ``Γ⁻¹`` and update it
#: with the Woodbury identity (see the module docstring).
ITERATIVE_SIZE = 1000
#: Relative residual ``‖Γθ - z‖ / ‖z‖`` an updated solution must reach to be accepted.
ITERATIVE_RTOL = 1e-10
#: Solves after which ``Γ⁻¹`` is computed afresh even if the residuals stay small.
REFACTOR_EVERY = 250

#: Entries of the work array of one LSTDQ.add pass (16 MiB); longer batches go in pieces.
_W_BUDGET = 2**21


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
        self._lu: np.ndarray | None = None          # LAPACK's work copy of Γ (direct path)
        self._untried = set(range(basis.n_actions))   # actions add() has not seen yet
        self._inverse: np.ndarray | None = None       # Γ⁻¹ of the last large solve
        self._pending: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []   # (a, φ, V row)
        self._pending_rows = 0
        self._since_refactor = 0
        #: Solves of the large-problem path: ``"updated"`` (Woodbury update accepted) and
        #: ``"factored"`` (``Γ⁻¹`` computed afresh).
        self.solve_counts = {"updated": 0, "factored": 0}

    @property
    def Gamma(self) -> np.ndarray:
        """``Γ`` (n × n), always a C-ordered, writeable float array: :meth:`add` and the
        Woodbury update write into its rows in place (an assigned array that is not is
        copied)."""
        return self._gamma

    @Gamma.setter
    def Gamma(self, value: np.ndarray) -> None:
        self._gamma = np.require(value, dtype=float, requirements=["C", "W"])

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
        a = np.asarray(a, dtype=np.int64)
        if a.size == 0:
            return
        G = self.Gamma.reshape(na, nb, na * nb)      # a view: Γ is C-ordered
        z = self.z.reshape(na, nb)
        # rows grouped by action (stable: the order within an action is kept); each row
        # of w is φ(x) in its action's block minus γ φ(x') in the next action's block,
        # and each action's rows of Γ get one matrix product (in place on large problems)
        m = len(a)
        chunk = max(256, _W_BUDGET // (na * nb))
        if m > chunk:                 # long batches (offline data) in pieces: bounded memory
            for i in range(0, m, chunk):
                part = slice(i, i + chunk)
                self.add(phi[part], a[part], r[part], phi_next[part], a_next[part])
            return
        order = np.argsort(a, kind="stable")
        counts = np.bincount(a, minlength=na)
        p_all = phi[order]
        w = np.zeros((m, na, nb))
        w[np.arange(m), a[order]] = p_all
        w[np.arange(m), a_next[order]] -= self.gamma * phi_next[order]
        w = w.reshape(m, -1)
        r_all = r[order]
        if self._inverse is None and self.n_transitions == 0 and na * nb > ITERATIVE_SIZE:
            self._inverse = self._diagonal_inverse()
        if self._inverse is not None:
            self._pending_rows += m
            if self._pending_rows > na * nb // 4:    # cheaper to invert afresh
                self._inverse, self._pending = None, []
            else:
                self._pending.append((a[order], p_all, w))
        large = na * nb > ITERATIVE_SIZE
        start = 0
        for act, count in enumerate(counts.tolist()):
            if count:
                rows = slice(start, start + count)
                start += count
                p = p_all[rows]
                if large:       # Γ's rows += pᵀ w as one in-place GEMM (Fortran views)
                    blas.dgemm(1.0, w[rows].T, p.T, trans_b=1, beta=1.0, c=G[act].T,
                               overwrite_c=1)
                else:
                    G[act] += p.T @ w[rows]
                z[act] += p.T @ r_all[rows]
        if self._untried:
            self._untried.difference_update(np.flatnonzero(counts).tolist())
        self.n_transitions += m

    def solve(self) -> np.ndarray:
        """``θ`` solving ``Γ θ = z`` (least squares if ``Γ`` is singular).

        An action no transition has used has a diagonal row block in ``Γ``
        (the regularization, and a diagonal prior if one was added): its
        parameters are ``z / diag`` exactly (0 without a prior), and the other
        unknowns are solved for without them. So greedy ties among untried
        actions still go to the first one, not to rounding noise.
        """
        untried = self._untried_blocks()
        if not untried:
            if self.z.size > ITERATIVE_SIZE:
                return self._iterative_solve()
            if self._lu is None:
                self._lu = np.empty(self.Gamma.shape, order="F")
            return self._lu_solve(self.Gamma, self.z, self._lu)
        nb = self.basis.grid.size
        idx_u = np.concatenate([np.arange(u * nb, (u + 1) * nb) for u in untried])
        idx_k = np.setdiff1d(np.arange(self.z.size), idx_u)
        theta = np.empty_like(self.z)
        theta[idx_u] = self.z[idx_u] / self.Gamma[idx_u, idx_u]
        if idx_k.size:
            rhs = self.z[idx_k] - self.Gamma[np.ix_(idx_k, idx_u)] @ theta[idx_u]
            sub = self.Gamma[np.ix_(idx_k, idx_k)]
            theta[idx_k] = self._lu_solve(sub, rhs, np.empty(sub.shape, order="F"))
        return theta

    def _untried_blocks(self) -> list[int]:
        """Actions whose row block of ``Γ`` is still diagonal with a nonzero diagonal.

        Actions that :meth:`add` has seen are never untried again; the others
        are checked (``Γ`` may have been set directly, e.g. from a checkpoint)."""
        if not self._untried:
            return []
        nb = self.basis.grid.size
        for act in sorted(self._untried):
            rows = self.Gamma[act * nb:(act + 1) * nb]
            diag = rows[:, act * nb:(act + 1) * nb].diagonal()
            if np.count_nonzero(rows) != np.count_nonzero(diag) or not np.all(diag != 0):
                self._untried.discard(act)
        return sorted(self._untried)

    def _diagonal_inverse(self) -> np.ndarray | None:
        """``Γ⁻¹`` while ``Γ`` is still diagonal (the regularization and a diagonal
        prior), so that the first solves of a run are updates too; None otherwise."""
        diag = self.Gamma.diagonal()
        if not np.all(diag != 0.0) or np.count_nonzero(self.Gamma) != diag.size:
            return None
        inv = np.zeros(self.Gamma.shape)              # C order, as _woodbury updates it
        inv[np.diag_indices_from(inv)] = 1.0 / diag
        return inv

    def _iterative_solve(self) -> np.ndarray:
        """``Γθ = z`` from ``Γ⁻¹`` updated by the pending transitions, or a fresh inverse."""
        gamma, z = self.Gamma, self.z
        tol = ITERATIVE_RTOL * float(np.linalg.norm(z))
        pending, self._pending, self._pending_rows = self._pending, [], 0
        if self._inverse is not None and self._since_refactor < REFACTOR_EVERY:
            inv = self._inverse
            if pending:
                inv = self._woodbury(inv, pending)
            theta = None if inv is None else self._accepted(inv, gamma, z, tol)
            if theta is not None:
                self._inverse = inv
                self._since_refactor += 1
                self.solve_counts["updated"] += 1
                return theta
            del inv                           # refused: freed before the fresh inverse
        del pending
        self.solve_counts["factored"] += 1
        self._inverse, self._since_refactor = None, 0
        # the LU of Γᵀ (the Fortran-ordered view of a C-ordered copy of Γ), then getrs on
        # the identity (faster than getri), overwritten in place: (Γᵀ)⁻¹ in Fortran order
        # is Γ⁻¹ in C order, so a refactorization holds Γ, the LU and Γ⁻¹ and nothing
        # else of size n² (see lqrl.learning.run_size)
        lu, piv, info = lapack.dgetrf(np.array(gamma).T, overwrite_a=1)
        if info == 0:
            eye = np.eye(z.size).T
            inv_t, info = lapack.dgetrs(lu, piv, eye, overwrite_b=1)
            del lu
            if info == 0 and np.all(np.isfinite(inv_t)):
                inv = inv_t.T
                theta = self._accepted(inv, gamma, z, tol, strict=False)
                if theta is not None:
                    self._inverse = inv
                    return theta
        return np.linalg.lstsq(gamma, z, rcond=None)[0]

    @staticmethod
    def _accepted(inv: np.ndarray, gamma: np.ndarray, z: np.ndarray, tol: float,
                  strict: bool = True) -> np.ndarray | None:
        """``θ = Γ⁻¹ z``, refined once if its residual exceeds ``tol``.

        None if ``θ`` is not finite, or if ``strict`` and the refined residual
        still exceeds ``tol``."""
        theta = inv @ z
        residual = z - gamma @ theta
        if not np.linalg.norm(residual) <= tol:
            theta += inv @ residual
            residual = z - gamma @ theta
            if strict and not np.linalg.norm(residual) <= tol:
                return None
        return theta if np.all(np.isfinite(theta)) else None

    def _woodbury(self, inv: np.ndarray,
                  pending: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
                  ) -> np.ndarray | None:
        """``(Γ + U Vᵀ)⁻¹`` from ``Γ⁻¹``, in place; None (``Γ⁻¹`` untouched) if the
        capacitance matrix ``I + Vᵀ Γ⁻¹ U`` is singular.

        ``U`` is block-sparse (column ``k`` is ``φ(x_k)`` in one action block),
        and so is ``Vᵀ`` (row ``k`` is nonzero in at most two blocks, the action
        taken and the next action), so both products with ``Γ⁻¹`` run over the
        nonzero blocks only; the final rank-``k`` update is one in-place GEMM.
        """
        nb = self.basis.grid.size
        acts = np.concatenate([p[0] for p in pending])
        phis = np.concatenate([p[1] for p in pending])
        v = np.concatenate([p[2] for p in pending])          # Vᵀ, (k, n)
        pending.clear()                                     # the blocks' copies are freed
        ugt = np.empty((acts.size, inv.shape[1]))           # (Γ⁻¹ U)ᵀ, row k for column k
        vg = np.zeros((acts.size, inv.shape[1]))            # Vᵀ Γ⁻¹
        for act in range(self.basis.n_actions):
            block = slice(act * nb, (act + 1) * nb)
            cols = np.flatnonzero(acts == act)
            if cols.size:
                ugt[cols] = phis[cols] @ inv[:, block].T
            rows = np.flatnonzero(np.any(v[:, block] != 0.0, axis=1))
            if rows.size:
                vg[rows] += v[rows, block] @ inv[block]
        cap = v @ ugt.T
        del v
        cap[np.diag_indices_from(cap)] += 1.0               # I + Vᵀ Γ⁻¹ U
        # cap⁻¹ is formed (k × k): its product with the k × n rows is a GEMM, faster than
        # triangular solves with n right-hand sides; the residual check judges the result
        try:
            right = np.linalg.inv(cap) @ vg                 # cap⁻¹ Vᵀ Γ⁻¹
        except np.linalg.LinAlgError:                       # singular: factor Γ afresh
            return None
        del vg
        # Γ⁻¹ -= (Γ⁻¹ U) right as the transposed GEMM on Fortran-ordered views, so that
        # BLAS updates the C-ordered inverse in place and copies no operand
        # (the kept Γ⁻¹ is C-ordered: the diagonal start and the refactorization make it so)
        blas.dgemm(-1.0, right.T, ugt.T, trans_b=1, beta=1.0, c=inv.T, overwrite_c=1)
        return inv

    @staticmethod
    def _lu_solve(gamma: np.ndarray, z: np.ndarray, buffer: np.ndarray) -> np.ndarray:
        # LAPACK's LU of Γ in a Fortran-ordered buffer (0.48 vs 0.59 ms for
        # numpy.linalg.solve at n = 243), the same factorization numpy uses
        buffer[...] = gamma
        lu, piv, info = lapack.dgetrf(buffer, overwrite_a=1)
        if info == 0:
            theta, info = lapack.dgetrs(lu, piv, z)
            if info == 0 and np.all(np.isfinite(theta)):
                return theta
        return np.linalg.lstsq(gamma, z, rcond=None)[0]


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
