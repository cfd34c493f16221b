"""A plant simulating a python-control :class:`~control.NonlinearIOSystem`.

The plant's state is the system's state: lqrl learns on the full state, so the
learner is assumed to observe every state of ``sys`` (its output function is
not used). A discrete-time system is stepped with its update function; a
continuous-time one is integrated over each sampling period with the input
held constant (zero-order hold), by fixed-step fourth-order Runge-Kutta or by
:func:`scipy.integrate.solve_ivp`. After every step each periodic state (an
angle, say) is wrapped to ``[low, high)`` and every other state is saturated
to its box. See ``docs/nonlinear.md``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import control
import numpy as np
from scipy.integrate import solve_ivp

from lqrl._validation import check_int, check_positive, fail
from lqrl.errors import InvalidParameterError, PlantError
from lqrl.plants.base import BoxedPlant

__all__ = ["IVP_METHODS", "NonlinearPlant", "check_periodic", "constrain"]

#: The integration methods of :func:`scipy.integrate.solve_ivp` a plant accepts.
IVP_METHODS: tuple[str, ...] = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


def check_periodic(periodic: Any, n: int, name: str = "periodic") -> tuple[bool, ...]:
    """``periodic`` as a tuple of ``n`` bools (None: all False), or an error naming ``name``.

    Parameters
    ----------
    periodic : sequence of bool or None
        One flag per state: True wraps the state to its interval, False saturates it.
    n : int
        Number of states.
    name : str
        Parameter name for error messages.

    Returns
    -------
    tuple of bool
    """
    if periodic is None:
        return (False,) * n
    if isinstance(periodic, (str, bytes)) or not isinstance(periodic, (Sequence, np.ndarray)):
        raise fail(name, f"a sequence of {n} bools (one per state)", periodic)
    flags = list(periodic)
    if len(flags) != n or not all(isinstance(f, (bool, np.bool_)) for f in flags):
        raise fail(name, f"a sequence of {n} bools (one per state)", flags)
    return tuple(bool(f) for f in flags)


def constrain(x: np.ndarray, low: np.ndarray, high: np.ndarray,
              wrap: np.ndarray) -> np.ndarray:
    """States ``x`` (..., n) with the ``wrap`` (bool, n) ones wrapped to ``[low, high)``
    and the others saturated to ``[low, high]``."""
    out = np.minimum(np.maximum(x, low), high)
    if wrap.any():
        w = low + np.mod(x - low, high - low)
        w = np.where(w >= high, low, w)          # rounding of mod at the top
        out = np.where(wrap, w, out)
    return out


def _state_names(sys: control.NonlinearIOSystem) -> list[str]:
    try:
        return list(sys.state_labels)
    except (AttributeError, TypeError):
        return []


class NonlinearPlant(BoxedPlant):
    """A :class:`control.NonlinearIOSystem` (or :class:`control.StateSpace`) as a plant.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        The model. Its state is the plant's state (the learner observes all of
        it); its output function is ignored.
    state_low, state_high : array_like, shape (sys.nstates,)
        State box. Non-periodic states are saturated to it after every step,
        periodic ones wrapped to ``[low, high)``.
    input_low, input_high : array_like, shape (sys.ninputs,)
        Input box. An input outside it is an error, not clipped.
    dt : float, optional
        Sampling period (s). Required for a continuous-time system; for a
        discrete-time one it defaults to ``sys.dt`` and must equal it.
    method : str
        ``"rk4"`` (fixed-step Runge-Kutta, ``substeps`` steps per sample),
        ``"solve_ivp"`` (scipy's ``RK45``) or a :func:`scipy.integrate.solve_ivp`
        method name (:data:`IVP_METHODS`). Ignored for discrete-time systems.
    substeps : int
        Runge-Kutta steps per sampling period (``method="rk4"``).
    rtol, atol : float
        Tolerances of :func:`~scipy.integrate.solve_ivp`.
    periodic : sequence of bool, optional
        One flag per state; True wraps the state (e.g. an angle in ``[-π, π)``).
    params : dict, optional
        Parameter values passed to the update function, over ``sys.params``.

    Raises
    ------
    InvalidParameterError
        For a system of the wrong kind, boxes whose sizes differ from the
        system's state or input count (the message names the system and its
        states), a bad ``dt``, ``method``, ``substeps`` or ``periodic``.
    """

    def __init__(
        self,
        sys: control.NonlinearIOSystem,
        state_low: Any,
        state_high: Any,
        input_low: Any,
        input_high: Any,
        dt: float | None = None,
        *,
        method: str = "rk4",
        substeps: int = 1,
        rtol: float = 1e-8,
        atol: float = 1e-10,
        periodic: Sequence[bool] | None = None,
        params: Mapping[str, Any] | None = None,
    ) -> None:
        if not isinstance(sys, control.NonlinearIOSystem):
            raise fail("sys", "a control.NonlinearIOSystem", type(sys).__name__)
        n, m = sys.nstates, sys.ninputs
        if not n or not m:
            raise fail("sys", "a system with at least one state and one input",
                       f"{sys.name!r} with {n} states and {m} inputs")
        for what, count, low, high in (("state", n, state_low, state_high),
                                       ("input", m, input_low, input_high)):
            sizes = {np.size(low), np.size(high)}
            if sizes != {count}:
                labels = _state_names(sys) if what == "state" else list(sys.input_labels)
                raise InvalidParameterError(
                    f"{what}_low, {what}_high: expected {count} entries, one per {what} of "
                    f"system {sys.name!r} {labels}, got {sorted(sizes)}")
        self._dtime = bool(sys.isdtime(strict=True))
        super().__init__(self._sample_period(sys, dt), state_low, state_high, input_low,
                         input_high, n, m)
        self._sys = sys
        self._params = {**sys.params, **dict(params or {})}
        self._periodic = check_periodic(periodic, n)
        self._wrap = np.array(self._periodic, dtype=bool)
        self._span = self._shi - self._slo
        self._vectorised: bool | None = None   # whether updfcn takes columns of states
        if not isinstance(method, str) or method not in ("rk4", "solve_ivp", *IVP_METHODS):
            raise fail("method", f"'rk4', 'solve_ivp' or one of {list(IVP_METHODS)}", method)
        self._method = "RK45" if method == "solve_ivp" else method
        self._substeps = check_int("substeps", substeps, 1)
        self._rtol = check_positive("rtol", rtol)
        self._atol = check_positive("atol", atol)
        self._x = np.zeros(n)
        self._k = 0

    def _sample_period(self, sys: control.NonlinearIOSystem, dt: float | None) -> float:
        if not self._dtime:
            if dt is None:
                raise fail("dt", "a sampling period > 0 for the continuous-time system "
                           f"{sys.name!r}", dt)
            return check_positive("dt", dt)
        if sys.dt is True:  # discrete, period unspecified
            if dt is None:
                raise fail("dt", f"a sampling period > 0 (system {sys.name!r} has dt=True)", dt)
            return check_positive("dt", dt)
        if dt is not None and check_positive("dt", dt) != float(sys.dt):
            raise fail("dt", f"the discrete-time system's dt={sys.dt} (or None)", dt)
        return float(sys.dt)

    # -- properties ----------------------------------------------------------------
    @property
    def system(self) -> control.NonlinearIOSystem:
        """The simulated system."""
        return self._sys

    @property
    def periodic(self) -> tuple[bool, ...]:
        """One flag per state: True if the state is wrapped rather than saturated."""
        return self._periodic

    @property
    def method(self) -> str:
        """``"rk4"``, a :func:`~scipy.integrate.solve_ivp` method, or ``"discrete"``."""
        return "discrete" if self._dtime else self._method

    @property
    def substeps(self) -> int:
        """Runge-Kutta steps per sampling period."""
        return self._substeps

    @property
    def time(self) -> float:
        """Simulated time since the last :meth:`reset` (s)."""
        return self._k * self._dt

    # -- the protocol --------------------------------------------------------------
    def reset(self, x0: np.ndarray) -> np.ndarray:
        """Set the state to ``x0`` (finite, inside the closed state box) and return it."""
        self._x = self._checked_x0(x0).copy()
        self._k = 0
        return self._x.copy()

    def step(self, u: np.ndarray) -> np.ndarray:
        """Apply ``u`` (held over the sampling period) and return the next state.

        Raises
        ------
        InvalidParameterError
            If ``u`` has the wrong shape, is not finite or lies outside the input box.
        PlantError
            If the update function raises or returns a non-finite or wrongly
            shaped value, or the integrator fails.
        """
        u = self._checked_u(u)
        t = self._k * self._dt
        try:
            x = self._advance(t, self._x, u)
        except PlantError:
            raise
        except Exception as exc:  # the user's update function may raise anything
            raise PlantError(f"NonlinearPlant.step: the update function of {self._sys.name!r} "
                             f"raised {type(exc).__name__}: {exc} at t={t:g}") from exc
        if not np.all(np.isfinite(x)):
            raise PlantError(f"NonlinearPlant.step: non-finite state {x.tolist()} of "
                             f"{self._sys.name!r} at step {self._k}")
        self._x = self._constrain(x)
        self._k += 1
        return self._x.copy()

    def batch_step(self, x: np.ndarray, u: np.ndarray, t: float = 0.0) -> np.ndarray:
        """The next states of the rows of ``x`` (M, n) under ``u`` (M, m) from time ``t``.

        Implements :class:`~lqrl.plants.capabilities.SupportsBatchSteps` (the
        plant's own state is not changed). The update function is called once
        on the whole batch, with states as columns (``x`` of shape (n, M)), if
        it handles arrays so (checked on the first call against row-by-row
        calls); else row by row. Inputs are not checked against the box.

        Parameters
        ----------
        x : ndarray, shape (M, n)
            States.
        u : ndarray, shape (M, m)
            Inputs (saturated to the input box).
        t : float
            Time of the step (s), for time-varying systems.

        Raises
        ------
        PlantError
            If a next state is not finite.
        """
        xs = np.asarray(x, dtype=float).reshape(-1, self._slo.size)
        us = np.asarray(u, dtype=float).reshape(xs.shape[0], -1)
        if self._dtime or self._method == "rk4":
            f = self._batch_f(t, xs, us)
            out = (f(t, xs.T, us.T) if self._dtime
                   else _rk4(f, t, xs.T, us.T, self._dt, self._substeps)).T
        else:
            out = np.array([self._advance(t, a, b) for a, b in zip(xs, us)])
        if not np.all(np.isfinite(out)):
            raise PlantError(f"NonlinearPlant.batch_step: non-finite next state of "
                             f"{self._sys.name!r} at t={t:g}")
        return self._constrain(out)

    def _batch_f(self, t: float, xs: np.ndarray,
                 us: np.ndarray) -> Callable[[float, np.ndarray, np.ndarray], np.ndarray]:
        """The update function on columns of states: vectorised if it can be."""
        def rows(s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
            return np.column_stack([self._f(s, x[:, i], u[:, i]) for i in range(x.shape[1])])

        if self._vectorised is None:
            probe_x, probe_u = xs[:3].T, us[:3].T
            try:
                with np.errstate(all="ignore"):
                    got = np.asarray(self._sys.updfcn(t, probe_x, probe_u, self._params),
                                     dtype=float)
                self._vectorised = bool(got.shape == probe_x.shape and np.allclose(
                    got, rows(t, probe_x, probe_u), rtol=1e-12, atol=1e-12, equal_nan=True))
            except Exception:  # the user's function may refuse arrays in any way
                self._vectorised = False
        if not self._vectorised:
            return rows
        return lambda s, x, u: np.asarray(self._sys.updfcn(s, x, u, self._params), dtype=float)

    # -- internals -----------------------------------------------------------------
    def _f(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        out = np.asarray(self._sys.updfcn(t, x, u, self._params), dtype=float).reshape(-1)
        if out.shape != x.shape:
            raise PlantError(f"NonlinearPlant.step: the update function of {self._sys.name!r} "
                             f"returned shape {out.shape}, expected {x.shape}")
        return out

    def _advance(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The state one sampling period after ``(t, x)`` under the held input ``u``."""
        if self._dtime:
            return self._f(t, x.copy(), u)
        if self._method == "rk4":
            return _rk4(self._f, t, x, u, self._dt, self._substeps)
        with np.errstate(all="ignore"):
            sol = solve_ivp(lambda s, y: self._f(s, y, u), (t, t + self._dt), x,
                            method=self._method, rtol=self._rtol, atol=self._atol)
        if not sol.success:
            raise PlantError(f"NonlinearPlant.step: solve_ivp ({self._method}) failed on "
                             f"{self._sys.name!r} at t={t:g}: {sol.message}")
        return np.array(sol.y[:, -1], dtype=float)

    def _constrain(self, x: np.ndarray) -> np.ndarray:
        """Wrap the periodic states to ``[low, high)``, saturate the others."""
        return constrain(x, self._slo, self._shi, self._wrap)


def _rk4(f: Callable[[float, np.ndarray, np.ndarray], np.ndarray], t: float, x: np.ndarray,
         u: np.ndarray, dt: float, substeps: int) -> np.ndarray:
    """``substeps`` classical Runge-Kutta steps of ``dx/dt = f(t, x, u)`` over ``dt``."""
    h = dt / substeps
    x = np.array(x, dtype=float)
    with np.errstate(all="ignore"):  # a blow-up is reported as a non-finite state
        for i in range(substeps):
            s = t + i * h
            k1 = f(s, x, u)
            k2 = f(s + h / 2, x + (h / 2) * k1, u)
            k3 = f(s + h / 2, x + (h / 2) * k2, u)
            k4 = f(s + h, x + h * k3, u)
            x = x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x
