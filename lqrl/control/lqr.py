"""Discounted LQR through python-control, and monotonicity directions from its signs.

The discounted problem ``max Σ γ^k ρ(x_k, u_k)`` with ``ρ = -x^T Q x - u^T R u``
is the undiscounted LQR problem of the scaled system ``(√γ A, √γ B)``, so
:func:`control.dlqr` on that system gives the discounted gain (Bertsekas,
*Dynamic Programming and Optimal Control*, vol. 2, Sec. 3.2). python-control
returns ``K`` with ``u = -K x``; the paper writes ``u = L^T x``, so ``L = -K^T``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import control
import numpy as np

from lqrl._validation import as_matrix, check_gamma, check_positive
from lqrl.errors import InvalidParameterError, MonotonicityWarning
from lqrl.problems.problem import Problem

__all__ = ["DEFAULT_SIGN_RTOL", "LQRDesign", "discounted_lqr", "monotonicity_from_gain"]

#: A gain entry whose effect over the state box, ``|L[j, d]| · (high_d − low_d)``, is at
#: most this fraction of the largest such effect in the same input's row is treated as
#: zero: it carries no sign information.
DEFAULT_SIGN_RTOL: float = 1e-3


@dataclass(frozen=True)
class LQRDesign:
    """Result of :func:`discounted_lqr`.

    Attributes
    ----------
    L : ndarray, shape (ninputs, nstates)
        The discounted gain in the paper's convention: input ``j`` is
        ``u_j = L[j] @ x`` (so ``L[0]`` is the paper's vector ``L`` for a single
        input). Equal to ``-K`` of python-control.
    K : ndarray, shape (ninputs, nstates)
        python-control's gain (``u = -K x``).
    S : ndarray, shape (nstates, nstates)
        Solution of the Riccati equation of the scaled system; the value of
        state ``x`` under the unsaturated optimal policy is ``-x^T S x``.
    closed_loop_eigenvalues : ndarray
        Eigenvalues of ``A - B K`` of the *unscaled* system.
    delta_mon : ndarray of int, shape (ninputs, nstates)
        Monotonicity directions from the gain signs, entries in {-1, 0, +1}.
    gamma : float
        The discount factor used.
    """

    L: np.ndarray
    K: np.ndarray
    S: np.ndarray
    closed_loop_eigenvalues: np.ndarray
    delta_mon: np.ndarray
    gamma: float

    def policy(self, x: np.ndarray, problem: Problem | None = None) -> np.ndarray:
        """Linear feedback ``L x`` for states ``x`` (..., n), saturated if ``problem`` given.

        Parameters
        ----------
        x : ndarray, shape (..., n)
            States.
        problem : Problem, optional
            Saturate to its input box.

        """
        u = np.asarray(x, dtype=float) @ self.L.T
        return problem.saturate_input(u) if problem is not None else u


def monotonicity_from_gain(L: np.ndarray, rtol: float = DEFAULT_SIGN_RTOL,
                           *, span: np.ndarray | None = None,
                           stacklevel: int = 2) -> np.ndarray:
    """Monotonicity directions ``δ_mon`` from the signs of a gain ``L`` (ninputs, nstates).

    Entry ``(j, d)`` is ``sign(L[j, d])``, or 0 when its effect over the box,
    ``|L[j, d]| · span_d``, is at most ``rtol · max_d' |L[j, d']| · span_d'``:
    such an entry gives no knowledge, the policy of input ``j`` stays
    unconstrained along state ``d``, and a
    :class:`~lqrl.errors.MonotonicityWarning` says so. Weighing each entry by
    the width of its state's box makes the rule independent of the units:
    rescaling a state (radians to degrees) rescales its gain entry and its box
    inversely, and leaves ``δ_mon`` unchanged.

    Parameters
    ----------
    L : array_like, shape (ninputs, nstates)
    rtol : float
        Relative threshold (:data:`DEFAULT_SIGN_RTOL`).
    span : array_like, shape (nstates,), optional
        ``high - low`` of the state box (:func:`discounted_lqr` passes the
        problem's); default ones (the raw entries are compared).
    stacklevel : int
        Of the warning.

    Returns
    -------
    ndarray of int, shape (ninputs, nstates)
    """
    L = as_matrix("L", np.atleast_2d(np.asarray(L, dtype=float)), (None, None))
    rtol = check_positive("rtol", rtol, allow_zero=True)
    width = np.ones(L.shape[1]) if span is None else as_matrix(
        "span", np.atleast_1d(np.asarray(span, dtype=float)), (L.shape[1],))
    if np.any(width <= 0):
        raise InvalidParameterError(f"span: expected positive box widths, got {width.tolist()}")
    effect = np.abs(L) * width
    scale = np.max(effect, axis=1, keepdims=True)
    negligible = effect <= rtol * scale
    delta = np.where(negligible, 0, np.sign(L)).astype(int)
    for j, d in zip(*np.nonzero(negligible)):
        over = "" if span is None else f" x box width {width[d]:.3g}"
        warnings.warn(
            f"LQR gain entry L[{j}, {d}] = {L[j, d]:.3g} is negligible (|L|{over} <= {rtol:g} "
            f"x {scale[j, 0]:.3g}); no monotonicity is imposed on input {j} along state {d}",
            MonotonicityWarning,
            stacklevel=stacklevel,
        )
    return delta


def discounted_lqr(
    problem: Problem, gamma: float | None = None, *, sign_rtol: float = DEFAULT_SIGN_RTOL
) -> LQRDesign:
    """Discounted LQR gain of ``problem`` (bounds ignored) and its ``δ_mon``.

    Parameters
    ----------
    problem : Problem
        Supplies ``A``, ``B``, ``Q``, ``R`` and (by default) ``gamma``.
    gamma : float, optional
        Overrides ``problem.gamma``; must lie in ``[0, 1)``.
    sign_rtol : float
        Relative tolerance below which a gain entry's effect over the state box
        counts as zero, see :func:`monotonicity_from_gain`.

    Returns
    -------
    LQRDesign
    """
    g = problem.gamma if gamma is None else check_gamma(gamma)
    s = np.sqrt(g)
    try:
        K, S, _ = control.dlqr(s * problem.A, s * problem.B, problem.Q, problem.R)
    except (np.linalg.LinAlgError, ValueError, control.ControlArgument) as exc:
        raise InvalidParameterError(
            f"system: expected (sqrt(gamma) A, sqrt(gamma) B) stabilisable with a stabilising "
            f"Riccati solution, got none for gamma={g}: {str(exc).splitlines()[0]}") from exc
    K = np.asarray(K, dtype=float)
    L = -K
    eig = np.linalg.eigvals(problem.A - problem.B @ K)
    return LQRDesign(
        L=L,
        K=K,
        S=np.asarray(S, dtype=float),
        closed_loop_eigenvalues=eig,
        delta_mon=monotonicity_from_gain(L, sign_rtol, span=problem.state_high
                                         - problem.state_low, stacklevel=3),
        gamma=g,
    )
