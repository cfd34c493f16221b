"""A physical check of a policy: does it bring the plant to the equilibrium and hold it?

:func:`holds_equilibrium` simulates one rollout (on the problem's plant, as
:func:`~lqrl.evaluation.scoring.rollout` does) and asks whether the chosen
states stay within a tolerance of the equilibrium (the origin) over the last
part of it. For the pendulum swing-up, ``holds_equilibrium(problem, policy,
[-π, 0], states=[0], tolerance=0.2)`` is "swings up from rest hanging down":
``|α| < 0.2`` rad over the last second of a 5-s rollout. Periodic states are
measured the short way round the circle.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from lqrl._validation import as_matrix, check_positive, fail
from lqrl.evaluation.scoring import rollout
from lqrl.plants.base import Plant
from lqrl.problems.problem import Problem

__all__ = ["distance_to_equilibrium", "holds_equilibrium"]


def distance_to_equilibrium(problem: Problem, x: np.ndarray) -> np.ndarray:
    """``|x_d|`` per state, the periodic ones the short way round their period.

    Parameters
    ----------
    problem : Problem
    x : array_like, shape (M, nstates)

    Returns
    -------
    ndarray, shape (M, nstates)
    """
    xs = as_matrix("x", np.atleast_2d(x), (None, problem.nstates))
    out = np.abs(xs)
    period = np.asarray(problem.state_high) - np.asarray(problem.state_low)
    for d, per in enumerate(problem.periodic):
        if per:
            out[:, d] = np.abs(xs[:, d] - period[d] * np.round(xs[:, d] / period[d]))
    return out


def holds_equilibrium(problem: Problem, policy: Callable[[np.ndarray], np.ndarray],
                      x0: Sequence[float] | np.ndarray, *, duration: float = 5.0,
                      hold: float = 1.0, tolerance: float | Sequence[float] = 0.2,
                      states: Sequence[int] | None = None,
                      plant: Plant | None = None) -> bool:
    """Whether ``policy`` from ``x0`` keeps ``states`` within ``tolerance`` of the
    equilibrium over the last ``hold`` seconds of a ``duration``-second rollout.

    Parameters
    ----------
    problem : Problem
    policy : callable
        Maps states (M, n) to inputs (M, m), as for :func:`~lqrl.evaluation.scoring.score`.
    x0 : array_like, shape (nstates,)
        Initial state, e.g. ``[-π, 0]``: the pendulum at rest hanging down.
    duration : float
        Length of the rollout (s), 5.
    hold : float
        Final stretch (s) over which the states must stay close, 1; at most ``duration``.
    tolerance : float or sequence of float
        Largest allowed distance from the equilibrium, one value or one per entry of
        ``states`` (0.2).
    states : sequence of int, optional
        Indices of the states checked; default all.
    plant : Plant, optional
        Simulate this plant; default as :func:`~lqrl.evaluation.scoring.rollout`.

    Returns
    -------
    bool
    """
    duration = check_positive("duration", duration)
    hold = check_positive("hold", hold)
    if hold > duration:
        raise fail("hold", f"at most duration ({duration} s)", hold)
    idx = list(range(problem.nstates)) if states is None else list(states)
    if not idx or not all(isinstance(i, (int, np.integer)) and 0 <= i < problem.nstates
                          for i in idx):
        raise fail("states", f"state indices in [0, {problem.nstates})", states)
    tol = np.broadcast_to(np.asarray(tolerance, dtype=float), (len(idx),)) if np.ndim(
        tolerance) == 0 else as_matrix("tolerance", tolerance, (len(idx),))
    if np.any(tol <= 0):
        raise fail("tolerance", "positive distances", tolerance)
    traj = rollout(problem, policy, x0, duration, plant=plant)["x"]
    last = max(1, int(round(hold / problem.dt)))
    dist = distance_to_equilibrium(problem, traj[-last:])[:, idx]
    return bool(np.all(dist < tol))
