"""A plant simulating a discrete-time linear model, with state saturation."""

from __future__ import annotations

from typing import Any

import control
import numpy as np

from lqrl._validation import fail
from lqrl.errors import PlantError
from lqrl.plants.base import BoxedPlant
from lqrl.plants.capabilities import LinearDynamics

__all__ = ["LinearPlant"]


class LinearPlant(BoxedPlant):
    """``x' = sat(A x + B u)`` for a discrete :class:`control.StateSpace`.

    Implements :class:`~lqrl.plants.capabilities.SupportsCompiledSteps`: the
    learning loop may make its steps in compiled code.

    Parameters
    ----------
    system : control.StateSpace
        Discrete-time model; its ``dt`` is the plant's sampling period.
    state_low, state_high : array_like
        State box; the next state is clipped to it after every step (the
        paper's "restricted to their domains using saturation"; no wrapping).
    input_low, input_high : array_like
        Input box. An input outside it is an error, not clipped: saturating
        the action is the policy's job.
    """

    def __init__(
        self,
        system: control.StateSpace,
        state_low: np.ndarray,
        state_high: np.ndarray,
        input_low: np.ndarray,
        input_high: np.ndarray,
    ) -> None:
        if not isinstance(system, control.StateSpace) or not system.isdtime(strict=True) or (
            system.dt is True
        ):
            raise fail("system", "a discrete-time control.StateSpace with numeric dt",
                       getattr(system, "dt", type(system).__name__))
        self._A = np.asarray(system.A, dtype=float)
        self._B = np.asarray(system.B, dtype=float)
        n, m = self._B.shape
        super().__init__(float(system.dt), state_low, state_high, input_low, input_high, n, m)
        self._x = np.zeros(n)
        self._k = 0
        # |A x + B u| is bounded on the boxes; only if that bound could overflow does
        # a step need to check its result for inf/NaN
        xmax = np.maximum(np.abs(self._slo), np.abs(self._shi))
        umax = np.maximum(np.abs(self._ilo), np.abs(self._ihi))
        with np.errstate(over="ignore"):
            bound = np.abs(self._A) @ xmax + np.abs(self._B) @ umax
        self._may_overflow = not bool(np.all(bound < 1e300))

    def compiled_dynamics(self, actions: np.ndarray) -> LinearDynamics | None:
        """``(A, B, state_low, state_high)`` for the compiled loop of
        :mod:`lqrl.learning.kernels`, which steps this plant with ``actions``
        without calling :meth:`step`; None where :meth:`step` has checks the
        loop does not repeat (an action outside the input box, a possible
        overflow) or a subclass has changed :meth:`step`.

        Parameters
        ----------
        actions : ndarray, shape (n_actions, m)
            The discrete actions the compiled loop applies.

        """
        if type(self).step is not LinearPlant.step:
            return None
        acts = np.asarray(actions, dtype=float)
        if self._may_overflow or acts.ndim != 2 or acts.shape[1] != self._ilo.size or not (
                np.all(acts >= self._ilo) and np.all(acts <= self._ihi)):
            return None
        return LinearDynamics(np.ascontiguousarray(self._A), np.ascontiguousarray(self._B),
                              self._slo, self._shi)

    def is_model_of(self, problem: Any) -> bool:
        """True if this plant is ``problem``'s linear model: same ``A``, ``B``, ``dt``
        and boxes, and :meth:`step` not changed by a subclass."""
        return (type(self).step is LinearPlant.step and problem.plant_is_model
                and self.dt == problem.dt
                and np.array_equal(self._A, problem.A) and np.array_equal(self._B, problem.B)
                and np.array_equal(self._slo, problem.state_low)
                and np.array_equal(self._shi, problem.state_high)
                and np.array_equal(self._ilo, problem.input_low)
                and np.array_equal(self._ihi, problem.input_high))

    def sync(self, x: np.ndarray, steps: int) -> None:
        """Take the state ``x`` reached by ``steps`` steps made outside :meth:`step`.

        Parameters
        ----------
        x : ndarray, shape (n,)
            The state the compiled steps ended in.
        steps : int
            How many steps they made.

        """
        self._x = np.array(x, dtype=float)
        self._k += int(steps)

    def reset(self, x0: np.ndarray) -> np.ndarray:
        """Set the state to ``x0`` (must lie inside the state box) and return it."""
        self._x = self._checked_x0(x0).copy()
        self._k = 0
        return self._x.copy()

    def step(self, u: np.ndarray) -> np.ndarray:
        """Apply ``u`` for one sampling period and return the saturated next state."""
        u = self._checked_u(u)
        x = self._A @ self._x
        x += self._B @ u
        if self._may_overflow and not np.isfinite(x).all():
            raise PlantError(f"LinearPlant.step: non-finite state {x} at step {self._k}")
        np.maximum(x, self._slo, out=x)
        np.minimum(x, self._shi, out=x)
        self._x = x
        self._k += 1
        return x.copy()
