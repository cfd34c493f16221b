"""Scores of policies: the average discounted return over a grid of initial states.

The return of each initial state is truncated after ``K`` steps, where ``K`` is
the smallest integer with ``γ^K · max|ρ| / (1 - γ) <= tol``: the rewards left
out can change the return by at most ``tol`` (the paper's 0.1). Simulations use
the problem's model (with the same state saturation as the plants), with
learning and exploration off.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from lqrl._validation import as_matrix, check_positive, fail
from lqrl.errors import InvalidParameterError
from lqrl.problems.problem import Problem

if TYPE_CHECKING:  # pragma: no cover
    from lqrl.learning.loop import LearningResult

__all__ = ["discounted_returns", "horizon", "learning_curve", "rollout", "score"]


def horizon(problem: Problem, tol: float = 0.1) -> int:
    """Steps ``K`` for which the truncated return is within ``tol`` of the infinite one."""
    tol = check_positive("tol", tol)
    g = problem.gamma
    bound = problem.reward_bound()
    if g == 0.0 or bound == 0.0:
        return 1
    return max(1, math.ceil(math.log(tol * (1.0 - g) / bound) / math.log(g)))


def _initial_states(problem: Problem, x0: np.ndarray | None) -> np.ndarray:
    """``x0`` validated (shape, finite, inside the state box), or the problem's grid."""
    return problem.eval_states if x0 is None else problem.check_states("x0", x0)


def discounted_returns(problem: Problem, x0: np.ndarray,
                        act: Callable[[np.ndarray], np.ndarray], steps: int) -> np.ndarray:
    """Returns of states ``x0`` (..., n) under the batched policy ``act`` (..., n) -> (..., m)."""
    A, B = problem.A, problem.B
    x = np.array(x0, dtype=float)
    total = np.zeros(x.shape[:-1])
    disc = 1.0
    for _ in range(steps):
        u = act(x)
        total += disc * problem.reward(x, u)
        x = np.clip(x @ A.T + u @ B.T, problem.state_low, problem.state_high)
        disc *= problem.gamma
    return total


def score(problem: Problem, policy: Callable[[np.ndarray], np.ndarray],
          x0: np.ndarray | None = None, tol: float = 0.1) -> float:
    """Mean discounted return of ``policy`` over the initial states ``x0``.

    Parameters
    ----------
    problem : Problem
    policy : callable
        Maps states of shape (M, n) to inputs of shape (M, m); every lqrl policy
        does, and so does e.g. ``lambda x: np.clip(x @ L.T, -10, 10)``. Inputs are
        saturated to the problem's input bounds before being applied.
    x0 : array_like, shape (M, n), optional
        Initial states; default ``problem.eval_states`` (the paper's X0 for the
        DC motor).
    tol : float
        Truncation tolerance of the return (0.1).
    """
    states = _initial_states(problem, x0)
    m = problem.ninputs

    def act(x: np.ndarray) -> np.ndarray:
        u = np.asarray(policy(x), dtype=float)
        if u.size != x.shape[0] * m:
            raise InvalidParameterError(
                f"policy: expected {m} input(s) per state, i.e. shape ({x.shape[0]}, {m}), "
                f"got shape {u.shape}")
        if not np.all(np.isfinite(u)):
            raise fail("policy", "finite inputs", u[~np.isfinite(u)][:3])
        return problem.saturate_input(u.reshape(x.shape[0], m))

    return float(np.mean(discounted_returns(problem, states, act, horizon(problem, tol))))


def learning_curve(problem: Problem, result: LearningResult, x0: np.ndarray | None = None,
                   tol: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Scores of every policy snapshot of a learning run.

    All snapshots are simulated together, as one batch of shape
    (snapshots, initial states). Monotone policies act with their continuous
    saturated output; greedy policies with their discrete greedy action.

    Returns
    -------
    times, scores : ndarray, shape (S,)
    """
    states = _initial_states(problem, x0)
    params = result.params                          # (S, P, N)
    grid = result.grid
    S = params.shape[0]
    x_init = np.broadcast_to(states, (S, *states.shape))
    if result.algorithm == "monotone":
        def act(x: np.ndarray) -> np.ndarray:
            phi = grid(x.reshape(-1, x.shape[-1])).reshape(S, -1, grid.size)
            return problem.saturate_input(np.einsum("smn,spn->smp", phi, params))
    else:
        actions = result.actions

        def act(x: np.ndarray) -> np.ndarray:
            phi = grid(x.reshape(-1, x.shape[-1])).reshape(S, -1, grid.size)
            q = np.einsum("smn,san->sma", phi, params)
            return actions[np.argmax(q, axis=2)]
    returns = discounted_returns(problem, x_init, act, horizon(problem, tol))
    return result.times.copy(), returns.mean(axis=1)


def rollout(problem: Problem, policy: Callable[[np.ndarray], np.ndarray], x0: np.ndarray,
            duration: float) -> dict[str, np.ndarray]:
    """Controlled trajectory from one initial state.

    Returns a dict with ``t`` (K+1,), ``x`` (K+1, n), ``u`` (K, m) and ``r`` (K,).
    """
    x = as_matrix("x0", np.ravel(x0), (problem.nstates,))
    steps = int(round(check_positive("duration", duration) / problem.dt))
    xs, us, rs = [x], [], []
    for _ in range(steps):
        u = problem.saturate_input(np.reshape(policy(x[None, :]), (problem.ninputs,)))
        rs.append(problem.reward(x, u))
        x = problem.saturate_state(problem.A @ x + problem.B @ u)
        xs.append(x)
        us.append(u)
    return {"t": np.arange(steps + 1) * problem.dt, "x": np.array(xs), "u": np.array(us),
            "r": np.array(rs)}
