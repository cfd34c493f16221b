"""The plant contract shared by every simulated or co-simulated system.

A plant is anything with ``dt``, ``state_bounds``, ``input_bounds``,
``reset(x0)``, ``step(u)`` and ``close()``; learners see nothing else, so a
linear model, a nonlinear model and an FMU are interchangeable. The rules each
member follows (what it accepts, returns and raises) are in ``docs/plants.md``;
:func:`~lqrl.plants.checks.check_plant` (defined in :mod:`lqrl.plants.checks`,
re-exported here) is the conformance check that every plant in lqrl passes
(and a user's plant should).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from lqrl._validation import as_bounds, check_positive, fail
from lqrl.errors import InvalidParameterError
from lqrl.plants.checks import Violation, check_plant, plant_violations

__all__ = ["BoxedPlant", "Plant", "Violation", "check_plant", "plant_violations"]


@runtime_checkable
class Plant(Protocol):
    """A discrete-time system sampled every ``dt`` seconds.

    ``dt`` is a float > 0; ``state_bounds`` and ``input_bounds`` are ``(low,
    high)`` pairs of float arrays. ``reset(x0)`` sets the state and returns the
    actual initial state (a new float array of shape ``(nstates,)``);
    ``step(u)`` applies the input ``u`` (shape ``(ninputs,)``) over one sampling
    period and returns the next state as a new array, saturated to
    ``state_bounds`` (or wrapped, for a periodic state). A bad state or input
    raises :class:`~lqrl.errors.InvalidParameterError`, a failure of the plant
    :class:`~lqrl.errors.PlantError`. ``close()`` frees resources and may be
    called more than once; a plant may be a context manager. See
    ``docs/plants.md``.
    """

    @property
    def dt(self) -> float: ...

    @property
    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]: ...

    @property
    def input_bounds(self) -> tuple[np.ndarray, np.ndarray]: ...

    def reset(self, x0: np.ndarray) -> np.ndarray:
        """Set the state to ``x0`` and return the actual initial state.

        Parameters
        ----------
        x0 : ndarray, shape (nstates,)
            The initial state, inside the state box.
        """
        ...

    def step(self, u: np.ndarray) -> np.ndarray:
        """Apply ``u`` over one sampling period and return the next state.

        Parameters
        ----------
        u : ndarray, shape (ninputs,)
            The input, inside the input box.
        """
        ...

    def close(self) -> None: ...


class BoxedPlant:
    """What lqrl's plants share: the sampling period, the state and input boxes,
    the check of an initial state, and the context-manager protocol.

    Parameters
    ----------
    dt : float
        Sampling period (s).
    state_low, state_high, input_low, input_high : array_like
        The boxes; ``nstates``/``ninputs`` fix their sizes when given.
    """

    def __init__(self, dt: float, state_low: np.ndarray, state_high: np.ndarray,
                 input_low: np.ndarray, input_high: np.ndarray, nstates: int | None = None,
                 ninputs: int | None = None) -> None:
        self._dt = check_positive("dt", dt)
        self._slo, self._shi = as_bounds("state bounds", state_low, state_high, nstates)
        self._ilo, self._ihi = as_bounds("input bounds", input_low, input_high, ninputs)
        self._ilo_l, self._ihi_l = self._ilo.tolist(), self._ihi.tolist()

    @property
    def dt(self) -> float:
        """Sampling period (s)."""
        return self._dt

    @property
    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)`` of the state box."""
        return self._slo.copy(), self._shi.copy()

    @property
    def input_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)`` of the input box."""
        return self._ilo.copy(), self._ihi.copy()

    def _checked_x0(self, x0: np.ndarray) -> np.ndarray:
        """``x0`` as a float array, refused unless finite, of the right shape, in the box."""
        x = np.asarray(x0, dtype=float)
        if x.shape != self._slo.shape:
            raise InvalidParameterError(
                f"x0: expected shape {self._slo.shape}, got shape {x.shape}")
        if not np.all(np.isfinite(x)) or np.any((x < self._slo) | (x > self._shi)):
            raise fail("x0", f"a finite state inside [{self._slo.tolist()}, "
                       f"{self._shi.tolist()}]", x)
        return x

    def _checked_u(self, u: np.ndarray) -> np.ndarray:
        """``u`` as a float vector, refused unless of the input count and in the box.

        An input outside the box is an error, not clipped: saturating the
        action is the policy's job. NaN fails the box test too.
        """
        u = np.asarray(u, dtype=float)
        if u.shape != self._ilo.shape:
            u = u.reshape(-1) if u.size == self._ilo.size else u
            if u.shape != self._ilo.shape:
                raise InvalidParameterError(
                    f"u: expected shape {self._ilo.shape}, got shape {u.shape}")
        # Python floats: cheaper than three ufuncs for a few inputs
        if not all(lo <= v <= hi for v, lo, hi in zip(u.tolist(), self._ilo_l, self._ihi_l)):
            raise fail("u", f"an input inside [{self._ilo_l}, {self._ihi_l}]", u)
        return u

    def close(self) -> None:
        """Free resources (nothing here)."""

    def __enter__(self) -> BoxedPlant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
