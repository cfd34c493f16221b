"""The plant contract shared by every simulated or co-simulated system.

A plant is anything with ``dt``, ``state_bounds``, ``input_bounds``,
``reset(x0)``, ``step(u)`` and ``close()``; learners see nothing else, so a
linear model and an FMU are interchangeable. :func:`check_plant` is the
conformance check that every plant in lqrl passes (and a user's plant should).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from lqrl._validation import as_bounds, check_positive, fail
from lqrl.errors import InvalidParameterError, PlantError

__all__ = ["BoxedPlant", "Plant", "check_plant"]


@runtime_checkable
class Plant(Protocol):
    """A discrete-time system sampled every ``dt`` seconds.

    ``reset(x0)`` sets the state and returns it (as a float array of shape
    ``(nstates,)``); ``step(u)`` applies the input ``u`` (shape ``(ninputs,)``)
    over one sampling period and returns the next state, saturated to
    ``state_bounds``. ``close()`` frees resources; plants are context managers.
    """

    @property
    def dt(self) -> float: ...

    @property
    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]: ...

    @property
    def input_bounds(self) -> tuple[np.ndarray, np.ndarray]: ...

    def reset(self, x0: np.ndarray) -> np.ndarray: ...

    def step(self, u: np.ndarray) -> np.ndarray: ...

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

    def close(self) -> None:
        """Free resources (nothing here)."""

    def __enter__(self) -> BoxedPlant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def check_plant(plant: Plant, rng: np.random.Generator | int | None = 0, steps: int = 50) -> None:
    """Check that ``plant`` honours the :class:`Plant` contract.

    Raises
    ------
    AssertionError
        Naming the first broken rule.
    """
    rng = np.random.default_rng(rng)
    assert isinstance(plant, Plant), f"{type(plant).__name__} lacks Plant methods"
    assert isinstance(plant.dt, float) and plant.dt > 0, f"dt must be a float > 0, got {plant.dt!r}"
    slo, shi = (np.asarray(b) for b in plant.state_bounds)
    ilo, ihi = (np.asarray(b) for b in plant.input_bounds)
    assert slo.ndim == 1 and slo.shape == shi.shape and np.all(slo < shi), "bad state_bounds"
    assert ilo.ndim == 1 and ilo.shape == ihi.shape and np.all(ilo < ihi), "bad input_bounds"
    n, m = slo.size, ilo.size

    def run(x0: np.ndarray, us: np.ndarray) -> np.ndarray:
        x = plant.reset(x0)
        assert isinstance(x, np.ndarray) and x.shape == (n,), f"reset returned {x!r}"
        assert np.allclose(x, x0), "reset must return the state it was given"
        traj = [x.copy()]
        for u in us:
            x = plant.step(u)
            assert isinstance(x, np.ndarray) and x.shape == (n,), f"step returned {x!r}"
            assert np.all(np.isfinite(x)), "step returned a non-finite state"
            assert np.all((x >= slo) & (x <= shi)), f"state {x} left the bounds"
            traj.append(x.copy())
        return np.array(traj)

    x0 = rng.uniform(slo, shi)
    us = rng.uniform(ilo, ihi, size=(steps, m))
    first = run(x0, us)
    again = run(x0, us)
    assert np.array_equal(first, again), "reset to the same state must replay identically"
    extreme = np.tile(ihi, (steps, 1))
    run(shi.copy(), extreme)  # saturation at the upper corner
    for bad_x0 in (np.full(n + 1, 0.0), np.full(n, np.nan), shi + (shi - slo)):
        try:
            plant.reset(bad_x0)
        except (InvalidParameterError, PlantError):
            pass
        else:
            raise AssertionError(f"reset accepted the bad initial state {bad_x0}")
    plant.reset(slo.copy())
    for bad_u in (np.full(m + 1, 0.0), np.full(m, np.nan), ihi + 1.0):
        try:
            plant.step(bad_u)
        except (InvalidParameterError, PlantError):
            pass
        else:
            raise AssertionError(f"step accepted the bad input {bad_u}")
