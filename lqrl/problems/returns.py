"""Discounted returns of a policy on a problem's own model, and the horizon that
truncates them within a tolerance (the score's building blocks,
:mod:`lqrl.evaluation.scoring`, also used by the LQR-seeded start).

The return of each initial state is truncated after ``K`` steps, where ``K`` is
the smallest integer with ``γ^K · max|ρ| / (1 - γ) <= tol``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from lqrl._validation import check_positive

if TYPE_CHECKING:  # pragma: no cover
    from lqrl.plants.capabilities import SupportsBatchSteps
    from lqrl.problems.problem import Problem

__all__ = ["discounted_returns", "horizon"]


def horizon(problem: Problem, tol: float = 0.1) -> int:
    """Steps ``K`` for which the truncated return is within ``tol`` of the infinite one.

    Parameters
    ----------
    problem : Problem
        Supplies γ and the reward bound.
    tol : float
        Largest truncation error of the return.

    """
    tol = check_positive("tol", tol)
    g = problem.gamma
    bound = problem.reward_bound()
    if g == 0.0 or bound == 0.0:
        return 1
    return max(1, math.ceil(math.log(tol * (1.0 - g) / bound) / math.log(g)))


def discounted_returns(problem: Problem, x0: np.ndarray,
                       act: Callable[[np.ndarray], np.ndarray], steps: int,
                       plant: SupportsBatchSteps | None = None) -> np.ndarray:
    """Returns of states ``x0`` (..., n) under the batched policy ``act`` (..., n) -> (..., m).

    The dynamics are the problem's linear model with state saturation, or the
    ``plant``'s :meth:`~lqrl.plants.capabilities.SupportsBatchSteps.batch_step`.

    Parameters
    ----------
    problem : Problem
        The model, reward and γ.
    x0 : ndarray, shape (..., n)
        Initial states.
    act : callable
        The batched policy ``(..., n) -> (..., m)``.
    steps : int
        Steps of each return (see :func:`horizon`).
    plant : SupportsBatchSteps, optional
        Dynamics to use instead of the problem's model.

    """
    A, B = problem.A, problem.B
    x = np.array(x0, dtype=float)
    total = np.zeros(x.shape[:-1])
    disc = 1.0
    for k in range(steps):
        u = act(x)
        total += disc * problem.reward(x, u)
        if plant is None:
            x = np.clip(x @ A.T + u @ B.T, problem.state_low, problem.state_high)
        else:
            x = plant.batch_step(x.reshape(-1, x.shape[-1]), u.reshape(-1, u.shape[-1]),
                                 k * problem.dt).reshape(x.shape)
        disc *= problem.gamma
    return total
