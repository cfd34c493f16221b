"""The steps of a learning run between two events, compiled or in Python.

Between an improvement, a snapshot and a trial start the learner only acts
(Algorithms 1 and 2, lines 5-6). :func:`make_stepper` returns the object that
makes those steps: the compiled loop of :mod:`lqrl.learning.kernels` where the plant is
a :class:`~lqrl.plants.LinearPlant` it can repeat, Python steps through
:meth:`Plant.step` otherwise (FMUs, user plants).

A segment comes back as a :class:`Segment`. The compiled loop also returns
what LSTD-Q needs of it (lines 7-8): the RBF vectors ``φ(x)``, ``φ(x')`` and
the policy's action at ``x'``, which it computes anyway; for Python segments
they are computed in one numpy batch per block.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from lqrl.errors import PlantError
from lqrl.plants.base import Plant
from lqrl.plants.linear import LinearPlant

__all__ = ["CompiledSteps", "PythonSteps", "Segment", "make_stepper"]


class Segment(NamedTuple):
    """Transitions ``(x, a, x')`` of consecutive steps, with their LSTD-Q features
    ``(φ(x), φ(x'), h(x'))`` where the stepper computed them (else None)."""

    x: np.ndarray
    a: np.ndarray
    x_next: np.ndarray
    features: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


class PythonSteps:
    """Steps through :meth:`Plant.step` and the learner's single-state policy."""

    def __init__(self, learner: Any, plant: Plant) -> None:
        self._act, self._step = learner._act, plant.step
        self._actions, self._n = learner.problem.actions, learner.problem.nstates

    def __call__(self, x: np.ndarray, explore: np.ndarray,
                 random_actions: np.ndarray) -> tuple[np.ndarray, Segment]:
        """Act from ``x`` for ``len(explore)`` steps; the last state and the segment."""
        act, step, actions = self._act, self._step, self._actions
        xs, aa, xn = [], [], []
        try:
            for e, r in zip(explore.tolist(), random_actions.tolist()):
                a = r if e else act(x)
                x_next = step(actions[a])
                xs.append(x)
                aa.append(a)
                xn.append(x_next)
                x = x_next
        except PlantError as exc:      # the learner reports how far the run got
            exc.steps_in_segment = len(xs)
            raise
        n = self._n
        return x, Segment(np.array(xs).reshape(-1, n), np.array(aa, dtype=np.int64),
                          np.array(xn).reshape(-1, n))

    def features(self, x: np.ndarray, x_next: np.ndarray,
                 params: np.ndarray) -> None:
        """None: the learner computes the features of Python segments itself."""
        return None


class CompiledSteps:
    """Steps of a :class:`~lqrl.plants.LinearPlant` in :func:`lqrl.learning.kernels.run_segment`."""

    def __init__(self, learner: Any, plant: LinearPlant, linear: tuple[np.ndarray, ...],
                 kind: int) -> None:
        from lqrl.learning import kernels  # numba is imported only when it is used

        self._kernels = kernels
        self._learner, self._plant, self._linear, self._kind = learner, plant, linear, kind
        prob, grid = learner.problem, learner.grid
        self._n, self._size = prob.nstates, grid.size
        self._acts = np.ascontiguousarray(prob.actions, dtype=float)
        self._lo, self._hi = prob.input_low, prob.input_high
        self._rbf = (grid._c_all, grid._iw_all, grid._offsets)

    def __call__(self, x: np.ndarray, explore: np.ndarray,
                 random_actions: np.ndarray) -> tuple[np.ndarray, Segment]:
        """Act from ``x`` for ``len(explore)`` steps; the last state and the segment."""
        count, n, size = len(explore), self._n, self._size
        xs, xn = np.empty((count, n)), np.empty((count, n))
        aa, a_next = np.empty(count, dtype=np.int64), np.empty(count, dtype=np.int64)
        phi, phi_next = np.empty((count, size)), np.empty((count, size))
        self._kernels.run_segment(x, *self._linear, self._acts, explore, random_actions,
                                  *self._rbf, self._kind, self._learner._current[0], self._lo,
                                  self._hi, xs, aa, xn, phi, phi_next, a_next)
        self._plant._advance(xn[-1], count)
        return xn[-1].copy(), Segment(xs, aa, xn, (phi, phi_next, a_next))

    def features(self, x: np.ndarray, x_next: np.ndarray,
                 params: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(φ(x), φ(x'), h(x'))`` of logged transitions, computed as the loop does
        (bit for bit: a resumed run continues with the same numbers)."""
        count, size = len(x), self._size
        phi, phi_next = np.empty((count, size)), np.empty((count, size))
        a_next = np.empty(count, dtype=np.int64)
        self._kernels.features(np.ascontiguousarray(x, dtype=float),
                               np.ascontiguousarray(x_next, dtype=float), *self._rbf,
                               self._kind, params, self._acts, self._lo, self._hi, phi,
                               phi_next, a_next)
        return phi, phi_next, a_next


def make_stepper(learner: Any, plant: Plant) -> PythonSteps | CompiledSteps:
    """The stepper for ``learner``'s run on ``plant``.

    Compiled (:mod:`lqrl.learning.kernels`) for a :class:`~lqrl.plants.LinearPlant`
    (or a subclass that keeps its ``step``) whose boxes rule out overflow and
    whose input box holds every action, unless ``config.compiled`` is False;
    Python steps for any other plant.
    """
    # exactly LinearPlant's step: a subclass that changes step() must have it called
    if learner.config.compiled and isinstance(plant, LinearPlant) and (
            type(plant).step is LinearPlant.step):
        linear = plant._kernel_arrays(learner.problem.actions)
        kind = learner._kernel_kind() if linear is not None else None
        if kind is not None:
            return CompiledSteps(learner, plant, linear, kind)
    return PythonSteps(learner, plant)
