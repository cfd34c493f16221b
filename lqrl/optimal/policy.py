"""The DP's greedy policies: the tabulated one (an lqrl Policy) and the one-step look-ahead.

:func:`tabulated_policy` takes the greedy level of the last backup at every
node as that node's input: a :class:`~lqrl.policies.TabulatedPolicy`, which
scores, saves and exports like a learned policy. :class:`LookAheadPolicy`
chooses at any state the level maximising ``ρ(x, u_l) + γ V(f(x, u_l))`` with
the interpolated value and the dynamics the table was computed on: the
classical greedy policy of a grid DP, which needs those dynamics at run time
(it cannot be exported) and is what the reference scores measure.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lqrl.optimal.grid import StateGrid
from lqrl.policies.tabulated import TabulatedPolicy
from lqrl.problems.problem import Problem

__all__ = ["LookAheadPolicy", "tabulated_policy"]


def tabulated_policy(problem: Problem, grid: StateGrid, levels: np.ndarray,
                     choice: np.ndarray) -> TabulatedPolicy:
    """The :class:`TabulatedPolicy` whose input at node ``s`` is ``levels[choice[s]]``,
    saturated to the problem's input box, with its discrete actions for learning."""
    table = np.asarray(levels, dtype=float)[np.asarray(choice)].T
    return TabulatedPolicy(grid, table, problem.input_low, problem.input_high,
                           problem.actions)


class LookAheadPolicy:
    """``h(x) = argmax_l ρ(x, u_l) + γ V(f(x, u_l))`` over the levels (ties to the first).

    Parameters
    ----------
    problem : Problem
        Reward and discount.
    grid : StateGrid
    value : ndarray, shape (grid.size,)
        The value at the nodes.
    levels : ndarray, shape (L, m)
    step : callable
        ``step(x (M, n), u (M, m)) -> x' (M, n)``: the dynamics of the table.
    """

    def __init__(self, problem: Problem, grid: StateGrid, value: np.ndarray,
                 levels: np.ndarray, step: Callable[[np.ndarray, np.ndarray], np.ndarray]
                 ) -> None:
        self.problem, self.grid, self.levels, self.step = problem, grid, levels, step
        self.value = np.asarray(value, dtype=float)

    def q_values(self, x: np.ndarray) -> np.ndarray:
        """``ρ(x, u_l) + γ V(f(x, u_l))`` for states ``x`` (M, n): shape (M, L)."""
        xs = np.atleast_2d(np.asarray(x, dtype=float))
        m, n_levels = xs.shape[0], self.levels.shape[0]
        x_all = np.repeat(xs, n_levels, axis=0)             # state-major, level-minor
        u_all = np.tile(self.levels, (m, 1))
        q = (self.problem.reward(x_all, u_all) + self.problem.gamma
             * self.grid.interpolate(self.value, self.step(x_all, u_all)))
        return np.asarray(q).reshape(m, n_levels)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Inputs: (m,) for one state (n,), (M, m) for (M, n)."""
        u = self.levels[np.argmax(self.q_values(x), axis=1)]
        return u[0] if np.ndim(x) == 1 else u
