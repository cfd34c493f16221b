"""Value iteration on a transition table, accelerated as modified policy iteration.

Each iteration is one greedy backup over every node and level (its largest
change is the Bellman residual ``‖T V - V‖∞``), followed by cheap evaluation
sweeps of the greedy levels it chose (Gauss-Seidel, in place), which move
``V`` most of the way to that policy's value before the next backup. Started
from the lower bound ``min ρ / (1 - γ)``, every iterate stays below the optimal
value and rises to it (Puterman, *Markov Decision Processes*, Sec. 6.5); the
iteration stops once the residual is below ``tol``, so the value is within
``tol γ / (1 - γ)`` of the fixed point of the grid's Bellman operator.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from lqrl.errors import SolverError
from lqrl.optimal.transitions import Transitions

__all__ = ["Solution", "value_iteration"]


@dataclass(frozen=True)
class Solution:
    """Attributes
    ----------
    value : ndarray, shape (N,)
        The value at the nodes (flat, C order).
    choice : ndarray of int64, shape (N,)
        The greedy level index per node.
    iterations : int
        Greedy backups made.
    evaluation_sweeps : int
        Evaluation sweeps made between them.
    residual : float
        ``‖T V - V‖∞`` of the last backup.
    seconds : float
        CPU time of the iteration.
    """

    value: np.ndarray
    choice: np.ndarray
    iterations: int
    evaluation_sweeps: int
    residual: float
    seconds: float


def value_iteration(table: Transitions, gamma: float, tol: float = 1e-6,
                    max_iterations: int = 10_000, evaluation_sweeps: int = 200,
                    bar: Any = None) -> Solution:
    """Solve ``V = max_l [ρ_l + γ P_l V]`` on the table to a residual below ``tol``.

    Parameters
    ----------
    table : Transitions
    gamma : float
        Discount factor in ``[0, 1)``.
    tol : float
        Stop when the greedy backup changes no node by ``tol`` or more.
    max_iterations : int
        Greedy backups at most.
    evaluation_sweeps : int
        Evaluation sweeps at most after each backup (0: plain value iteration).
    bar : tqdm or None
        Advanced by one per backup, with the residual as postfix.

    Raises
    ------
    SolverError
        If the residual is still above ``tol`` after ``max_iterations`` backups.
    """
    from lqrl.optimal.kernels import evaluate, greedy_sweep

    start = time.process_time()
    n = table.grid.size
    floor = float(table.reward.min()) / (1.0 - gamma)
    v = np.full(n, floor)
    v_new = np.empty(n)
    choice = np.zeros(n, dtype=np.int64)
    sweeps = 0
    residual = np.inf
    for it in range(1, max_iterations + 1):
        residual = greedy_sweep(table.index, table.weight, table.reward, gamma, v, v_new,
                                choice)
        v, v_new = v_new, v
        if bar is not None:
            bar.update(1)
            bar.set_postfix(residual=f"{residual:.2e}", refresh=False)
        if residual < tol:
            return Solution(v, choice, it, sweeps, float(residual),
                            time.process_time() - start)
        if evaluation_sweeps:
            made, _ = evaluate(table.index, table.weight, table.reward, gamma, choice, v,
                               evaluation_sweeps, tol)
            sweeps += made
    raise SolverError(f"value iteration: residual {residual:.3g} after {max_iterations} "
                      f"backups, expected below tol={tol:g}; raise max_iterations")
