"""The steps of a learning run between two events, compiled or in Python.

Between an improvement, a snapshot and a trial start the learner only acts
(Algorithms 1 and 2, lines 5-6). :func:`make_stepper` returns the function that
makes those steps: the compiled loop of :mod:`lqrl.kernels` where the plant is
a :class:`~lqrl.plants.LinearPlant` it can repeat, Python steps through
:meth:`Plant.step` otherwise (FMUs, user plants).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from lqrl.plants.base import Plant
from lqrl.plants.linear import LinearPlant

__all__ = ["Stepper", "make_stepper"]

#: ``steps(x, explore, random_actions) -> (x_last, (x, a, x'))``
Stepper = Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, tuple]]


def make_stepper(learner: Any, plant: Plant) -> Stepper:
    """The function that makes the steps of a segment of ``learner``'s run (lines 5-6).

    ``steps(x, explore, random_actions)`` acts from ``x`` for
    ``len(explore)`` steps with the current policy and returns the last
    next state and the segment's ``(x, a, x')`` arrays. Compiled
    (:mod:`lqrl.kernels`) for a :class:`~lqrl.plants.LinearPlant` whose
    boxes rule out overflow, unless ``config.compiled`` is False; the
    same steps in Python for any other plant.
    """
    prob = learner.problem
    actions, n = prob.actions, prob.nstates
    linear = plant._kernel_arrays(actions) if (
        learner.config.compiled and isinstance(plant, LinearPlant)) else None
    kind = learner._kernel_kind() if linear is not None else None
    if kind is not None:
        from lqrl import kernels  # numba is imported only when it is used

        grid = learner.grid
        lo, hi = prob.input_low, prob.input_high
        acts = np.ascontiguousarray(actions, dtype=float)

        def compiled(x: np.ndarray, explore: np.ndarray,
                     random_actions: np.ndarray) -> tuple[np.ndarray, tuple]:
            count = len(explore)
            xs, aa, xn = np.empty((count, n)), np.empty(count, dtype=np.int64), np.empty(
                (count, n))
            kernels.run_segment(x, *linear, acts, explore, random_actions, grid._c_all,
                                grid._iw_all, grid._offsets, kind, learner._current[0], lo,
                                hi, xs, aa, xn)
            plant._advance(xn[-1], count)
            return xn[-1].copy(), (xs, aa, xn)

        return compiled
    act, step = learner._act, plant.step

    def python(x: np.ndarray, explore: np.ndarray,
               random_actions: np.ndarray) -> tuple[np.ndarray, tuple]:
        xs, aa, xn = [], [], []
        for e, r in zip(explore.tolist(), random_actions.tolist()):
            a = r if e else act(x)
            x_next = step(actions[a])
            xs.append(x)
            aa.append(a)
            xn.append(x_next)
            x = x_next
        return x, (np.array(xs).reshape(-1, n), np.array(aa, dtype=np.int64),
                   np.array(xn).reshape(-1, n))

    return python
