"""Data-driven redesign of the LQR: a linear model from transitions, and its discounted LQR.

Certainty equivalence: the least-squares fit ``x' ≈ A x + B u (+ c)`` of a
plant's transitions ``(x, u, x')`` is taken as the model, and the discounted
LQR of that model (:func:`lqrl.control.lqr.discounted_lqr`, the problem's
``Q``, ``R`` and ``γ``) is the redesigned controller. Transitions whose next
state was saturated to the state box carry the box, not the dynamics, and
are left out; a periodic state's change is unwrapped before the fit. The
optional constant ``c`` absorbs an offset (a load torque, a biased sensor); it
does not enter the gain. With ``coulomb=v``, a Coulomb friction term
``-B f sign(x_v)`` (friction levels ``f`` in input units, acting like an input
held over the step against the velocity state ``v``) is fitted too; it does not
enter the gain either, but gives the friction compensation
``u_c(x) = f sign(x_v)`` of :func:`friction_compensation`. With
``dead_zone=True``, an actuator dead zone ``-B w sign(u)`` (width ``w`` per
input, for inputs outside the zone) is fitted too, and
:func:`dead_zone_compensation` gives its inverse ``w sign(L x)``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from lqrl._validation import as_matrix, fail
from lqrl.control.lqr import DEFAULT_SIGN_RTOL, LQRDesign, discounted_lqr
from lqrl.errors import InvalidParameterError
from lqrl.problems.problem import Problem

__all__ = ["IdentifiedModel", "dead_zone_compensation", "friction_compensation", "identify",
           "redesign_lqr"]

#: Fits at most of a dead zone, each without the transitions whose input lies inside the
#: previous fit's zone (the estimate rises to the width as they leave the fit).
DEAD_ZONE_ITERATIONS: int = 50

#: A next state within this fraction of the box's span from a bound counts as saturated.
SATURATION_RTOL: float = 1e-9


@dataclass(frozen=True)
class IdentifiedModel:
    """A discrete linear model fitted to transitions (:func:`identify`).

    Attributes
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    c : ndarray, shape (n,)
        Constant term (zeros unless fitted with ``affine=True``).
    dt : float
        Sampling period of the transitions (s).
    residual_rms : ndarray, shape (n,)
        Root-mean-square one-step prediction error per state on the transitions used.
    n_used : int
        Transitions in the fit.
    n_dropped : int
        Transitions left out: their next state lay on the state box (or, with
        a friction term, their velocity changed sign).
    coulomb : ndarray, shape (m,), or None
        Identified Coulomb friction levels per input (input units), if fitted.
    coulomb_state : int or None
        The velocity state the friction opposes.
    dead_zone : ndarray, shape (m,), or None
        Identified dead-zone widths per input (input units), if fitted.
    """

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    dt: float
    residual_rms: np.ndarray
    n_used: int
    n_dropped: int
    coulomb: np.ndarray | None = None
    coulomb_state: int | None = None
    dead_zone: np.ndarray | None = None

    def system(self) -> control.StateSpace:
        """The model ``(A, B)`` as a discrete :class:`control.StateSpace` (outputs = states)."""
        n, m = self.B.shape
        return control.ss(self.A, self.B, np.eye(n), np.zeros((n, m)), self.dt)

    def problem(self, problem: Problem) -> Problem:
        """``problem`` with this model as its ``system`` (the certainty-equivalent problem)."""
        return dataclasses.replace(problem, system=self.system())

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One-step predictions ``A x + B u + c (- B f sign(x_v))`` of states (M, n)
        under inputs (M, m)."""
        x = np.asarray(x, dtype=float)
        out = x @ self.A.T + np.asarray(u) @ self.B.T + self.c
        if self.coulomb is not None:
            out = out - np.sign(x[:, [self.coulomb_state]]) * (self.B @ self.coulomb)
        if self.dead_zone is not None:
            u = np.asarray(u, dtype=float)
            acting = np.sign(u) * np.maximum(np.abs(u) - self.dead_zone, 0.0)
            out = out + (acting - u) @ self.B.T
        return out


def identify(problem: Problem, x: Any, u: Any, x_next: Any, *,
             affine: bool = False, coulomb: int | None = None,
             dead_zone: bool = False) -> IdentifiedModel:
    """Least-squares ``x' ≈ A x + B u (+ c)`` from transitions of ``problem``'s plant.

    Parameters
    ----------
    problem : Problem
        Supplies the sampling period, the state box (transitions whose next
        state lies on its bound are left out) and the periodic states (whose
        change is unwrapped).
    x, u, x_next : array_like, shapes (M, n), (M, m), (M, n)
        States, applied inputs and next states.
    affine : bool
        Also fit a constant term ``c``.
    coulomb : int, optional
        Index of a velocity state: also fit Coulomb friction ``-B f sign(x_v)``
        against it (``f`` in input units, the least-squares projection of the
        fitted term on the columns of ``B``). Transitions in which ``x_v``
        changes sign or starts at 0 are then left out: the friction's sign over
        them is not known.
    dead_zone : bool
        Also fit an actuator dead zone ``-B w sign(u)`` (width ``w`` per input,
        the projection of each fitted column on its column of ``B``); the fit
        is repeated without the transitions whose input lies inside the
        previous estimate of the zone until they no longer change (at most
        :data:`DEAD_ZONE_ITERATIONS` fits).

    Returns
    -------
    IdentifiedModel

    Raises
    ------
    InvalidParameterError
        If the arrays have the wrong shapes or non-finite entries, or the
        transitions left after the saturated ones do not determine the model
        (fewer than ``n + m (+ 1)`` of them, or inputs and states that do not
        excite every direction).
    """
    n, m = problem.nstates, problem.ninputs
    xs = as_matrix("x", x, (None, n))
    u = np.asarray(u, dtype=float)
    us = as_matrix("u", u[:, None] if u.ndim == 1 and m == 1 else u, (len(xs), m))
    xn = as_matrix("x_next", x_next, (len(xs), n))
    span = problem.state_high - problem.state_low
    wrap = np.array(problem.periodic, dtype=bool)
    near = SATURATION_RTOL * span
    on_box = ((np.abs(xn - problem.state_low) <= near)
              | (np.abs(xn - problem.state_high) <= near)) & ~wrap
    keep = ~np.any(on_box, axis=1)
    target = xn.copy()
    if wrap.any():
        delta = xn - xs
        delta = np.where(wrap, (delta + span / 2) % span - span / 2, delta)
        target = xs + delta
    if coulomb is not None and (isinstance(coulomb, bool) or not isinstance(
            coulomb, (int, np.integer)) or not 0 <= coulomb < n):
        raise fail("coulomb", f"the index of a velocity state in [0, {n}) or None", coulomb)
    if coulomb is not None:     # the friction's sign over a step is known if v keeps its sign
        keep &= np.sign(xs[:, coulomb]) * np.sign(target[:, coulomb]) > 0
    widths, used = None, None
    for _ in range(DEAD_ZONE_ITERATIONS if dead_zone else 1):
        use = keep if widths is None else keep & np.all(np.abs(us) > widths, axis=1)
        if used is not None and np.array_equal(use, used):
            break                    # the same transitions: the same fit
        A, B, c, levels, widths, resid, used = _fit(xs, us, target, use, affine, coulomb,
                                                    dead_zone)
    return IdentifiedModel(A=A, B=B, c=np.asarray(c, dtype=float), dt=problem.dt,
                           residual_rms=np.sqrt(np.mean(resid**2, axis=0)),
                           n_used=int(used.sum()), n_dropped=int((~used).sum()),
                           coulomb=levels, coulomb_state=coulomb, dead_zone=widths)


def _fit(xs: np.ndarray, us: np.ndarray, target: np.ndarray, keep: np.ndarray, affine: bool,
         coulomb: int | None, dead_zone: bool) -> tuple[Any, ...]:
    """One least-squares fit on the transitions ``keep``."""
    n, m = xs.shape[1], us.shape[1]
    extra = ([np.ones((len(xs), 1))] if affine else []) + (
        [-np.sign(xs[:, [coulomb]])] if coulomb is not None else []) + (
        [-np.sign(us)] if dead_zone else [])
    cols = n + m + sum(e.shape[1] for e in extra)
    reg = np.hstack([xs, us, *extra])[keep]
    if reg.shape[0] < cols:
        raise InvalidParameterError(
            f"x, u, x_next: expected at least {cols} transitions off the state box, got "
            f"{reg.shape[0]} of {len(xs)}")
    theta, _, rank, sv = np.linalg.lstsq(reg, target[keep], rcond=None)
    if rank < cols:
        raise fail("x, u, x_next", f"transitions that excite all {cols} regressors "
                   f"(states, inputs{', constant' if affine else ''}"
                   f"{', friction' if coulomb is not None else ''}"
                   f"{', dead zone' if dead_zone else ''})",
                   f"rank {rank} (singular values {np.round(sv, 6).tolist()})")
    resid = reg @ theta - target[keep]
    A, B = theta[:n].T, theta[n:n + m].T
    k = n + m
    c = theta[k] if affine else np.zeros(n)
    k += 1 if affine else 0
    levels = None
    if coulomb is not None:          # the friction term as inputs: B f ≈ fitted column
        levels = np.linalg.lstsq(B, theta[k], rcond=None)[0]
        k += 1
    widths = None
    if dead_zone:                    # column j ≈ B[:, j] w_j
        cols_dz = theta[k:k + m].T   # (n, m)
        widths = np.maximum(np.einsum("ij,ij->j", B, cols_dz) / np.einsum("ij,ij->j", B, B),
                            0.0)
    return A, B, c, levels, widths, resid, keep


def friction_compensation(model: IdentifiedModel, grid: Any,
                          samples: np.ndarray) -> np.ndarray | None:
    """RBF parameters ``ϑ`` (m, N) of the friction compensation ``f sign(x_v)``.

    The least-squares fit on ``grid`` (an :class:`~lqrl.learning.basis.RBFGrid`) at
    the states ``samples`` of the identified friction's compensation: added to an
    LQR gain (:class:`~lqrl.policies.LQRPlusRBFPolicy`) it cancels the friction
    the model identified, as far as the RBFs can represent a step. None if the
    model has no friction term.
    """
    if model.coulomb is None:
        return None
    target = np.sign(samples[:, [model.coulomb_state]]) * model.coulomb[None, :]
    return np.linalg.lstsq(grid(samples), target, rcond=None)[0].T


def dead_zone_compensation(model: IdentifiedModel, grid: Any, samples: np.ndarray,
                           gain: np.ndarray) -> np.ndarray | None:
    """RBF parameters ``ϑ`` (m, N) of the dead-zone inverse ``w sign(L x)`` for ``gain`` L.

    The least-squares fit on ``grid`` at the states ``samples``; added to the
    gain (:class:`~lqrl.policies.LQRPlusRBFPolicy`) it pushes the LQR's input
    out of the identified dead zone, as far as the RBFs can represent a step.
    None if the model has no dead-zone term.
    """
    if model.dead_zone is None:
        return None
    target = np.sign(samples @ np.atleast_2d(gain).T) * model.dead_zone[None, :]
    return np.linalg.lstsq(grid(samples), target, rcond=None)[0].T


def redesign_lqr(problem: Problem, model: IdentifiedModel, *,
                 sign_rtol: float = DEFAULT_SIGN_RTOL) -> LQRDesign:
    """The discounted LQR of the identified ``model`` with ``problem``'s ``Q``, ``R``, ``γ``.

    Raises
    ------
    InvalidParameterError
        If the identified model has no stabilising discounted LQR (as
        :func:`~lqrl.control.lqr.discounted_lqr`).
    """
    if not isinstance(model, IdentifiedModel):
        raise fail("model", "an IdentifiedModel (lqrl.control.identify.identify)",
                   type(model).__name__)
    if model.B.shape != (problem.nstates, problem.ninputs):
        raise fail("model", f"a model of {problem.nstates} states and {problem.ninputs} inputs",
                   f"B of shape {model.B.shape}")
    return discounted_lqr(model.problem(problem), sign_rtol=sign_rtol)
