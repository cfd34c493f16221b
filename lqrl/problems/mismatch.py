"""Plants that differ from their problem's model: the mismatches a control engineer meets.

Each function takes a :class:`~lqrl.problems.problem.Problem` and returns a new
problem with the same model, reward, boxes and score states, whose
:meth:`~lqrl.problems.problem.Problem.plant` is a
:class:`~lqrl.plants.nonlinear.NonlinearPlant` (batch-steppable, python-control
``NonlinearIOSystem``) simulating the model with a physical difference:

- :func:`heavier`: more inertia (a heavier load): the acceleration rows of the
  continuous-time model are divided by ``factor``;
- :func:`coulomb`: unmodelled Coulomb friction, ``level · tanh(v / speed)``
  in input units (the input that would balance it) against the velocity ``v``;
- :func:`dead_zone`: an actuator that ignores inputs below ``width`` and
  delivers ``u - width · sign(u)`` above it;
- :func:`weaker_actuator`: the input acts with ``gain`` times its modelled strength;
- :func:`mismatched`: any combination of them, in one plant.

The plant's continuous-time dynamics are
``ẋ_r = (A_c x + B_c (g · dz(u) - c · tanh(x_v / s)))_r / f_r``, where
``(A_c, B_c)`` is the continuous-time model whose zero-order hold is the
problem's ``(A, B)`` (the matrix logarithm of ``[[A, B], [0, I]]``, or
``continuous`` if given), ``f_r`` is the inertia factor of row ``r`` (1 for
the rows that are not accelerations), ``g`` the actuator gain, ``dz`` the
dead zone, ``c`` the Coulomb level and ``s`` its smoothing speed. With every
setting at its neutral value the plant is the model (to the integrator's
rounding). It is integrated by fixed-step Runge-Kutta with enough substeps
for the fastest mode of the modified model and the friction's slope ``c/s``.

:func:`mismatched_motor` is the paper's DC motor on a plant with the inertia
× 5 and 5 mN·m of Coulomb friction (``benchmarks/mismatch.py``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
from collections.abc import Sequence
from typing import Any

import control
import numpy as np
from scipy.linalg import expm, logm

from lqrl._validation import check_int, check_positive, fail
from lqrl.errors import InvalidParameterError
from lqrl.problems.problem import Problem

__all__ = ["DEFAULT_COULOMB_SPEED", "continuous_model", "coulomb", "dead_zone", "heavier",
           "mismatched", "mismatched_motor", "weaker_actuator"]

#: Speed (state units per second) below which the Coulomb friction is smoothed by
#: ``tanh``: within 1 % of ``level · sign(v)`` for ``|v| > 2.65 · speed``.
DEFAULT_COULOMB_SPEED: float = 0.05

#: Largest ``h · λ`` of a Runge-Kutta substep of length ``h`` on a mode of rate ``λ``
#: (well inside RK4's real stability interval of 2.78, so stiff friction stays accurate).
_RK4_STEP: float = 1.0


def continuous_model(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """``(A_c, B_c)`` whose zero-order hold at ``problem.dt`` is the problem's ``(A, B)``.

    The matrix logarithm of ``[[A, B], [0, I]]`` divided by ``dt``.

    Raises
    ------
    InvalidParameterError
        If the logarithm is not real or does not reproduce ``(A, B)`` to 1e-8
        (a model with eigenvalues on the negative real axis has no real
        continuous-time counterpart): pass ``continuous=(A_c, B_c)`` instead.
    """
    n, m = problem.nstates, problem.ninputs
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:], big[n:, n:] = problem.A, problem.B, np.eye(m)
    with np.errstate(all="ignore"):
        log = logm(big) / problem.dt
    back = expm(np.real(log) * problem.dt)
    if (np.max(np.abs(np.imag(log))) * problem.dt > 1e-9
            or not np.allclose(back, big, rtol=1e-8, atol=1e-10)):
        raise InvalidParameterError(
            f"problem: expected a discrete model with a real continuous-time counterpart "
            f"(matrix logarithm of [[A, B], [0, I]]), got {problem.name!r} with eigenvalues "
            f"{np.round(np.linalg.eigvals(problem.A), 6).tolist()}; pass continuous=(A_c, B_c)")
    log = np.real(log)
    return log[:n, :n], log[:n, n:]


def _check_continuous(problem: Problem, continuous: Any) -> tuple[np.ndarray, np.ndarray]:
    n, m = problem.nstates, problem.ninputs
    if continuous is None:
        return continuous_model(problem)
    try:
        Ac, Bc = (np.asarray(a, dtype=float) for a in continuous)
    except (TypeError, ValueError):
        raise fail("continuous", "a pair (A_c, B_c) of arrays", continuous) from None
    if Ac.shape != (n, n) or Bc.shape != (n, m):
        raise fail("continuous", f"(A_c, B_c) of shapes ({n}, {n}) and ({n}, {m})",
                   f"shapes {Ac.shape} and {Bc.shape}")
    return Ac, Bc


def _driven_rows(Bc: np.ndarray) -> np.ndarray:
    """Rows the input drives directly (the accelerations of a mechanical model)."""
    scale = np.max(np.abs(Bc))
    return np.flatnonzero(np.max(np.abs(Bc), axis=1) > 1e-6 * scale)


def mismatched(problem: Problem, *, inertia: float = 1.0, rows: Sequence[int] | None = None,
               actuator_gain: float = 1.0, dead_zone: float = 0.0, coulomb: float = 0.0,
               velocity: int | None = None, coulomb_speed: float = DEFAULT_COULOMB_SPEED,
               continuous: Any = None, substeps: int | None = None,
               name: str | None = None) -> Problem:
    """``problem`` with a plant that differs from its model in the ways given.

    Parameters
    ----------
    problem : Problem
        A problem whose plant is its linear model (no ``plant_factory``).
    inertia : float
        Factor (> 0) on the inertia: the rows ``rows`` of the continuous-time
        derivative are divided by it (1: as modelled).
    rows : sequence of int, optional
        The acceleration rows the inertia scales; default the rows the input
        drives directly (nonzero rows of ``B_c``). For a model with unactuated
        masses, list their acceleration rows too.
    actuator_gain : float
        Factor (> 0) on the input's effect (1: as modelled; 0.6 a weaker actuator).
    dead_zone : float
        Width (>= 0, input units) of the actuator's dead zone: each input ``u_j``
        acts as ``sign(u_j) · max(|u_j| - dead_zone, 0)``.
    coulomb : float
        Coulomb friction level (>= 0) in input units (e.g. volts for a motor:
        friction torque × R / K), acting through the input's column of ``B_c``
        (the first input's for several inputs) against the state ``velocity``.
    velocity : int, optional
        Index of the velocity state the friction opposes; default the single
        row the input drives (an error if there are several).
    coulomb_speed : float
        Smoothing speed ``s`` of ``tanh(v / s)`` (state units per second).
    continuous : (array_like, array_like), optional
        The continuous-time model ``(A_c, B_c)``; default from the discrete model
        (:func:`continuous_model`).
    substeps : int, optional
        Runge-Kutta substeps per sampling period; default the fewest that keep
        ``h · λ <= 1`` for the fastest mode and the friction's slope.
    name : str, optional
        Name of the new problem; default the problem's with the mismatch appended.

    Returns
    -------
    Problem
        Same model, reward, boxes and score states; ``plant()`` is the mismatched plant.

    Raises
    ------
    InvalidParameterError
        For a problem with its own plant, a non-positive factor, a negative
        width or level, a bad row or velocity index, or ``continuous`` of the
        wrong shapes.
    """
    from lqrl.plants.nonlinear import NonlinearPlant

    if not isinstance(problem, Problem):
        raise fail("problem", "an lqrl.Problem", type(problem).__name__)
    if problem.plant_factory is not None:
        raise fail("problem", "a problem whose plant is its linear model (variants are built "
                   "from the model)", f"{problem.name!r} with its own plant_factory")
    inertia = check_positive("inertia", inertia)
    gain = check_positive("actuator_gain", actuator_gain)
    width = check_positive("dead_zone", dead_zone, allow_zero=True)
    level = check_positive("coulomb", coulomb, allow_zero=True)
    speed = check_positive("coulomb_speed", coulomb_speed)
    Ac, Bc = _check_continuous(problem, continuous)
    n = problem.nstates
    driven = _driven_rows(Bc)
    acc_rows = driven if rows is None else np.asarray(_indices("rows", rows, n), dtype=int)
    v = None
    if level > 0:
        if velocity is None:
            if driven.size != 1:
                raise fail("velocity", f"the index of the velocity state (the input drives "
                           f"rows {driven.tolist()})", None)
            v = int(driven[0])
        else:
            v = _indices("velocity", [velocity], n)[0]
    scale = np.ones(n)
    scale[acc_rows] = inertia
    A = Ac / scale[:, None]
    B = Bc / scale[:, None]
    friction_col = B[:, 0].copy()
    slope = level * float(np.max(np.abs(friction_col))) / speed if v is not None else 0.0
    fastest = max(float(np.max(np.abs(np.linalg.eigvals(A)))), slope)
    if substeps is None:
        substeps = max(1, math.ceil(fastest * problem.dt / _RK4_STEP))
    substeps = check_int("substeps", substeps, 1)

    def rhs(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        if width > 0:
            u = np.sign(u) * np.maximum(np.abs(u) - width, 0.0)
        dx = A @ x + B @ (gain * u)
        if v is not None:
            force = level * np.tanh(np.asarray(x)[v] / speed)
            dx = dx - np.multiply.outer(friction_col, force)
        return dx

    label = name or f"{problem.name}~{_describe(inertia, gain, width, level)}"
    sys = control.nlsys(rhs, None, states=n, inputs=problem.ninputs, outputs=n,
                        name=re.sub(r"\W+", "_", label))
    factory = functools.partial(
        NonlinearPlant, sys, problem.state_low, problem.state_high, problem.input_low,
        problem.input_high, problem.dt, method="rk4", substeps=substeps,
        periodic=problem.periodic)
    factory().close()   # refuse bad settings now, not at plant()
    return dataclasses.replace(problem, plant_factory=factory, name=label)


def _indices(name: str, values: Sequence[int], n: int) -> list[int]:
    try:
        out = [int(i) for i in values]
    except (TypeError, ValueError):
        raise fail(name, f"state indices in [0, {n})", values) from None
    if not out or any(i < 0 or i >= n for i in out) or any(
            int(i) != i for i in values):
        raise fail(name, f"state indices in [0, {n})", list(values))
    return out


def _describe(inertia: float, gain: float, width: float, level: float) -> str:
    parts = []
    if inertia != 1:
        parts.append(f"inertia×{inertia:g}")
    if gain != 1:
        parts.append(f"actuator×{gain:g}")
    if width > 0:
        parts.append(f"dead-zone {width:g}")
    if level > 0:
        parts.append(f"coulomb {level:g}")
    return ",".join(parts) or "as-modelled"


def heavier(problem: Problem, factor: float, **options: Any) -> Problem:
    """``problem`` on a plant with ``factor`` times the inertia (a heavier load).

    ``options`` as for :func:`mismatched` (``rows`` above all)."""
    return mismatched(problem, inertia=factor, **options)


def coulomb(problem: Problem, level: float, **options: Any) -> Problem:
    """``problem`` on a plant with Coulomb friction ``level`` (input units).

    ``options`` as for :func:`mismatched` (``velocity``, ``coulomb_speed``)."""
    return mismatched(problem, coulomb=level, **options)


def dead_zone(problem: Problem, width: float, **options: Any) -> Problem:
    """``problem`` on a plant whose actuator has a dead zone of ``width`` (input units)."""
    return mismatched(problem, dead_zone=width, **options)


def weaker_actuator(problem: Problem, gain: float, **options: Any) -> Problem:
    """``problem`` on a plant whose input acts with ``gain`` times its modelled strength."""
    return mismatched(problem, actuator_gain=gain, **options)


def mismatched_motor(problem: Problem | None = None, *, inertia: float = 5.0,
                     friction_torque: float = 5e-3) -> Problem:
    """The paper's DC motor problem on a plant with ``inertia`` × J and Coulomb friction.

    ``J' ω̇ = -(b + K²/R) ω - τ_c tanh(ω / 0.05) + (K/R) u`` with ``J' = inertia · J``
    and ``τ_c = friction_torque`` (N·m; 5 mN·m by default), i.e. a friction level
    of ``τ_c R / K`` volts.

    Parameters
    ----------
    problem : Problem, optional
        Default :func:`lqrl.problems.dc_motor.dc_motor_problem` with the paper's motor.
    inertia, friction_torque : float
    """
    from lqrl.problems.dc_motor import DCMotorParameters, dc_motor_problem

    p = DCMotorParameters()
    problem = dc_motor_problem() if problem is None else problem
    level = check_positive("friction_torque", friction_torque, allow_zero=True) * p.R / p.K
    return mismatched(problem, inertia=inertia, coulomb=level, velocity=1,
                      name=f"dc_motor~inertia×{inertia:g},coulomb {friction_torque * 1e3:g} mN·m")
