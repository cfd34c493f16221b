"""The steps of a learning run between two events, compiled or in Python.

Between an improvement, a snapshot and a trial start the learner only acts
(Algorithms 1 and 2, lines 5-6). :func:`make_stepper` returns the object that
makes those steps: the compiled loop of :mod:`lqrl.learning.kernels` where the
plant declares :class:`~lqrl.plants.capabilities.SupportsCompiledSteps` and
the policy has a compiled form (:meth:`lqrl.policies.Policy.compiled`); the
same loop calling an FMU's C functions where the plant declares
:class:`~lqrl.plants.capabilities.SupportsCompiledFMUSteps`; Python steps
through :meth:`Plant.step` otherwise (other FMUs, user plants).

A segment comes back as a :class:`Segment`. The compiled loop also returns
what LSTD-Q needs of it (lines 7-8): the RBF vectors ``φ(x)``, ``φ(x')`` and
the policy's action at ``x'``, which it computes anyway; for Python segments
they are computed in one numpy batch per block.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from lqrl.errors import PlantError
from lqrl.learning.basis import RBFGrid
from lqrl.plants.base import Plant
from lqrl.plants.capabilities import (
    CompiledFMU,
    LinearDynamics,
    SupportsCompiledFMUSteps,
    SupportsCompiledSteps,
)
from lqrl.policies.base import Policy

__all__ = ["CompiledFMUSteps", "CompiledSteps", "PythonSteps", "Segment", "make_stepper"]


class Segment(NamedTuple):
    """Transitions ``(x, a, x')`` of consecutive steps, with their LSTD-Q features
    ``(φ(x), φ(x'), h(x'))`` where the stepper computed them (else None)."""

    x: np.ndarray
    a: np.ndarray
    x_next: np.ndarray
    features: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def _segment_buffers(count: int, n: int, size: int) -> tuple[np.ndarray, ...]:
    """Uninitialised ``xs, aa, xn, phi, phi_next, a_next`` of a ``count``-step segment."""
    xs, xn = np.empty((count, n)), np.empty((count, n))
    aa, a_next = np.empty(count, dtype=np.int64), np.empty(count, dtype=np.int64)
    phi, phi_next = np.empty((count, size)), np.empty((count, size))
    return xs, aa, xn, phi, phi_next, a_next


class PythonSteps:
    """Steps through :meth:`Plant.step` and the policy's single-state :meth:`Policy.act`."""

    def __init__(self, plant: Plant, actions: np.ndarray, nstates: int) -> None:
        self._step = plant.step
        self._actions = actions
        self._n = nstates

    def __call__(self, policy: Policy, x: np.ndarray, explore: np.ndarray,
                 random_actions: np.ndarray) -> tuple[np.ndarray, Segment]:
        """Act from ``x`` for ``len(explore)`` steps; the last state and the segment."""
        act, step, actions = policy.act, self._step, self._actions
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

    def features(self, policy: Policy, x: np.ndarray, x_next: np.ndarray) -> None:
        """None: the learner computes the features of Python segments itself."""
        return None


class CompiledSteps:
    """Steps of a plant's :class:`LinearDynamics` in :func:`lqrl.learning.kernels.run_segment`."""

    def __init__(self, plant: SupportsCompiledSteps, dynamics: LinearDynamics, grid: RBFGrid,
                 actions: np.ndarray, input_low: np.ndarray, input_high: np.ndarray) -> None:
        from lqrl.learning import kernels  # numba is imported only when it is used

        self._kernels = kernels
        self._sync: Callable[[np.ndarray, int], None] = plant.sync
        self._linear = tuple(dynamics)
        self._n, self._size = dynamics.A.shape[0], grid.size
        self._acts = np.ascontiguousarray(actions, dtype=float)
        self._lo, self._hi = input_low, input_high
        self._rbf = grid.kernel_arrays()

    def __call__(self, policy: Policy, x: np.ndarray, explore: np.ndarray,
                 random_actions: np.ndarray) -> tuple[np.ndarray, Segment]:
        """Act from ``x`` for ``len(explore)`` steps; the last state and the segment."""
        code, params, gain = policy.compiled()
        xs, aa, xn, phi, phi_next, a_next = _segment_buffers(len(explore), self._n, self._size)
        self._kernels.run_segment(x, *self._linear, self._acts, explore, random_actions,
                                  *self._rbf, code, params, gain, self._lo, self._hi, xs, aa,
                                  xn, phi, phi_next, a_next)
        self._sync(xn[-1], len(explore))
        return xn[-1].copy(), Segment(xs, aa, xn, (phi, phi_next, a_next))

    def features(self, policy: Policy, x: np.ndarray,
                 x_next: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(φ(x), φ(x'), h(x'))`` of logged transitions, computed as the loop does
        (bit for bit: a resumed run continues with the same numbers)."""
        code, params, gain = policy.compiled()
        count, size = len(x), self._size
        phi, phi_next = np.empty((count, size)), np.empty((count, size))
        a_next = np.empty(count, dtype=np.int64)
        self._kernels.features(np.ascontiguousarray(x, dtype=float),
                               np.ascontiguousarray(x_next, dtype=float), *self._rbf,
                               code, params, gain, self._acts, self._lo, self._hi, phi,
                               phi_next, a_next)
        return phi, phi_next, a_next


class CompiledFMUSteps(CompiledSteps):
    """Steps of an FMU in :func:`lqrl.learning.kernels.run_segment_fmu`: the policy and
    the features as :class:`CompiledSteps` computes them, each step the FMU's own
    C functions called as :meth:`Plant.step` calls them."""

    def __init__(self, plant: SupportsCompiledFMUSteps, fmu: CompiledFMU, grid: RBFGrid,
                 actions: np.ndarray, input_low: np.ndarray, input_high: np.ndarray) -> None:
        from lqrl.learning import kernels

        self._kernels = kernels
        self._failure = plant.compiled_failure
        self._fmu = fmu
        self._n, self._size = fmu.state_low.size, grid.size
        self._acts = np.ascontiguousarray(actions, dtype=float)
        self._lo, self._hi = input_low, input_high
        self._rbf = grid.kernel_arrays()
        self._err = np.zeros(4)

    def __call__(self, policy: Policy, x: np.ndarray, explore: np.ndarray,
                 random_actions: np.ndarray) -> tuple[np.ndarray, Segment]:
        """Act from ``x`` for ``len(explore)`` steps; the last state and the segment."""
        code, params, gain = policy.compiled()
        xs, aa, xn, phi, phi_next, a_next = _segment_buffers(len(explore), self._n, self._size)
        fmu = self._fmu
        done = self._kernels.run_segment_fmu(
            np.ascontiguousarray(x, dtype=float), fmu.handle, fmu.hidden_start, fmu.clock,
            fmu.memory, fmu.scratch, fmu.dt, fmu.state_low, fmu.state_high, self._acts,
            explore, random_actions,
            *self._rbf, code, params, gain, self._lo, self._hi, xs, aa, xn, phi, phi_next,
            a_next, self._err)
        if done < len(explore):
            exc = self._failure(self._err)
            exc.steps_in_segment = done  # type: ignore[attr-defined]
            raise exc
        return xn[-1].copy(), Segment(xs, aa, xn, (phi, phi_next, a_next))


def make_stepper(plant: Plant, policy: Policy, grid: RBFGrid, actions: np.ndarray,
                 input_low: np.ndarray, input_high: np.ndarray,
                 compiled: bool = True) -> PythonSteps | CompiledSteps | CompiledFMUSteps:
    """The stepper for a run on ``plant`` with policies like ``policy``.

    Compiled (:mod:`lqrl.learning.kernels`) when ``compiled`` is true, the
    plant supports compiled steps (linear dynamics, or an FMU's functions) for
    these ``actions`` and the policy has a compiled form; Python steps
    otherwise.
    """
    if compiled and isinstance(plant, SupportsCompiledSteps) and policy.compiled() is not None:
        dynamics = plant.compiled_dynamics(actions)
        if dynamics is not None:
            return CompiledSteps(plant, dynamics, grid, actions, input_low, input_high)
    if compiled and isinstance(plant, SupportsCompiledFMUSteps) and (
            policy.compiled() is not None):
        fmu = plant.compiled_fmu(actions)
        if fmu is not None:
            return CompiledFMUSteps(plant, fmu, grid, actions, input_low, input_high)
    return PythonSteps(plant, actions, grid.ndim)
