"""CVode over a model-exchange FMU, with compiled callbacks and a compiled period.

fmpy's :class:`~fmpy.sundials.CVodeSolver` integrates an FMU with CVode (BDF
with a dense Newton solver) and calls back into Python for every right-hand
side and event-indicator evaluation. :class:`CVodeSolver` sets up the same
CVode of fmpy's SUNDIALS libraries, the same way, but with compiled callbacks
(numba ``cfunc``\\ s) that call the FMU's ``fmi2SetTime``,
``fmi2SetContinuousStates``, ``fmi2GetDerivatives`` and
``fmi2GetEventIndicators`` through the function pointers of the driver's
handle (:mod:`lqrl.plants.fmu_abi`), which CVode hands them as its user data.

:func:`advance` makes one sampling period in compiled code: CVode to the end
of the period or to the next time event, and the step, time and state events
on the way (``fmi2CompletedIntegratorStep``, ``fmi2EnterEventMode``, the
iteration of ``fmi2NewDiscreteStates``, ``fmi2EnterContinuousTimeMode``, a
restart of CVode), as :func:`fmpy.simulate_fmu` handles them. The plant's
Python step and the compiled learning loop and scorer all call it, so they
give the same numbers.

What the two sides share lives in a float64 array, the driver's *memory*
(slots below): whether CVode restarts at the next period (after an
initialisation, a state set from outside, a jump of the held input), the
next time event, and scratch for the FMI calls' outputs.

Unlike fmpy's callbacks, a failing ``fmi2SetTime`` or ``fmi2SetContinuousStates``
inside the integrator stops it with the FMU's status (fmpy ignores those
statuses).
"""

from __future__ import annotations

import lqrl._numba_cache  # noqa: F401  (first: points numba's cache, see there)

# isort: split
import ctypes
import math
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from numba import types

from lqrl.plants.fmu_abi import (
    COMP,
    CV_ARRAY,
    CV_CVODE,
    CV_MEM,
    CV_PX,
    CV_REINIT,
    CV_X,
    F_CT_MODE,
    F_DERIVATIVES,
    F_EVENT,
    F_EVENT_MODE,
    F_GET_X,
    F_INDICATORS,
    F_INTEGRATOR,
    F_ME_TERMINATE,
    F_NEW_STATES,
    F_SET_X,
    I_CVODE,
    M_ATOL,
    M_EVENT_DEFINED,
    M_EVENT_TIME,
    M_EVENTS,
    M_FLAGS,
    M_INFO,
    M_RESTART,
    M_TOL,
    M_TRET,
    ME_COMPLETED,
    ME_ENTER_CT,
    ME_ENTER_EVENT,
    ME_ERR,
    ME_GET_DX,
    ME_GET_X,
    ME_GET_Z,
    ME_NEW_STATES,
    ME_NX,
    ME_NZ,
    ME_SET_TIME,
    ME_SET_X,
    ONE32,
    PARAMS,
    call1,
    call2,
    call3,
    call4,
    call5,
    doubles,
    failed,
    int32s,
    int64s,
    pointer1,
    record,
)

__all__ = ["CVodeSolver", "advance", "event_iteration", "new_memory"]

#: A target this close to the time (relative) is reached without CVode, which refuses
#: a first step below twice the unit roundoff ("tout too close to t0").
_TOO_CLOSE = 1e-15
#: ``CV_NORMAL``: CVode steps past the target time and interpolates back.
_CV_NORMAL = np.int32(1)
#: ``fmi2EventInfo`` as int32 words: newDiscreteStatesNeeded, terminateSimulation,
#: nextEventTimeDefined; nextEventTime is the float64 at byte 24.
_NEEDED, _TERMINATE, _DEFINED, _WHEN = 0, 1, 4, 3


def new_memory(tolerance: float, nx: int) -> np.ndarray:
    """A model-exchange driver's memory (slots ``M_*`` of :mod:`lqrl.plants.fmu_abi`)
    for ``nx`` continuous states: the integrator restarts at the first period, no
    time event."""
    memory = np.zeros(M_ATOL + max(nx, 1))
    memory[M_RESTART], memory[M_TOL] = 1.0, tolerance
    return memory


@numba.njit(cache=True)
def _callback_failure(h: np.ndarray, status: np.int32, code: int) -> np.int32:  # pragma: no cover
    """Record the first failure of a callback in the driver's record; CVode's "stop"."""
    err = doubles(h[ME_ERR], 4)
    if err[1] == 0.0:
        record(err, status, code, 0)
    return np.int32(-1)


@numba.njit(cache=True)
def _at(h: np.ndarray, t: float, y: int) -> np.int32:  # pragma: no cover - compiled
    """Set the FMU's time and continuous states to CVode's ``(t, y)``; 0, or -1 on a
    failure (recorded)."""
    c, nx = h[COMP], np.int64(h[ME_NX])
    st = call2(h[ME_SET_TIME], c, t)
    if failed(st):
        return _callback_failure(h, st, F_INTEGRATOR)
    if nx > 0:
        st = call3(h[ME_SET_X], c, pointer1(h[CV_ARRAY], y), nx)
        if failed(st):
            return _callback_failure(h, st, F_SET_X)
    return np.int32(0)


@numba.cfunc(types.int32(types.float64, types.int64, types.int64, types.int64), cache=True)
def _rhs(t: float, y: int, ydot: int, user_data: int) -> np.int32:  # pragma: no cover
    """CVode's right-hand side: ``ydot = f(t, y)`` of the FMU (user data: the handle)."""
    h = int64s(user_data, PARAMS)
    if _at(h, t, y) != 0:
        return np.int32(-1)
    dx, nx = pointer1(h[CV_ARRAY], ydot), np.int64(h[ME_NX])
    if nx == 0:                        # no continuous states: CVode integrates a dummy
        doubles(dx, 1)[0] = 0.0
        return np.int32(0)
    st = call3(h[ME_GET_DX], h[COMP], dx, nx)
    if failed(st):
        return _callback_failure(h, st, F_DERIVATIVES)
    return np.int32(0)


@numba.cfunc(types.int32(types.float64, types.int64, types.int64, types.int64), cache=True)
def _roots(t: float, y: int, gout: int, user_data: int) -> np.int32:  # pragma: no cover
    """CVode's root function: the FMU's event indicators at ``(t, y)``."""
    h = int64s(user_data, PARAMS)
    if _at(h, t, y) != 0:
        return np.int32(-1)
    st = call3(h[ME_GET_Z], h[COMP], gout, np.int64(h[ME_NZ]))
    if failed(st):
        return _callback_failure(h, st, F_INDICATORS)
    return np.int32(0)


@numba.njit(cache=True)
def event_iteration(h: np.ndarray, memory: np.ndarray,
                    err: np.ndarray) -> bool:  # pragma: no cover - compiled
    """``fmi2NewDiscreteStates`` until no new discrete states are needed; the next
    time event into ``memory``. False (``err`` filled) on a failure or a request to
    terminate."""
    base = memory.ctypes.data + 8 * M_INFO
    words, info = int32s(base, 8), doubles(base, 4)
    while True:
        info[:] = 0.0
        st = call2(h[ME_NEW_STATES], h[COMP], base)
        if failed(st):
            return record(err, st, F_NEW_STATES, 0)
        if words[_TERMINATE] != 0:
            return record(err, np.int32(-1), F_ME_TERMINATE, 0)
        defined = words[_DEFINED] != 0
        memory[M_EVENT_DEFINED] = 1.0 if defined else 0.0
        memory[M_EVENT_TIME] = info[_WHEN] if defined else 0.0
        if words[_NEEDED] == 0:
            return True


@numba.njit(cache=True)
def _restart(h: np.ndarray, time: float, err: np.ndarray) -> bool:  # pragma: no cover
    """CVode restarted at ``time`` from the FMU's continuous states."""
    nx = np.int64(h[ME_NX])
    if nx > 0:
        st = call3(h[ME_GET_X], h[COMP], h[CV_PX], nx)
        if failed(st):
            return record(err, st, F_GET_X, 0)
    flag = call3(h[CV_REINIT], h[CV_MEM], time, h[CV_X])
    if flag < 0:
        return record(err, flag, F_INTEGRATOR, I_CVODE)
    return True


@numba.njit(cache=True)
def _close(a: float, b: float, rel: float, absolute: float) -> bool:  # pragma: no cover
    """:func:`math.isclose`."""
    return abs(a - b) <= max(rel * max(abs(a), abs(b)), absolute)


@numba.njit(cache=True)
def advance(h: np.ndarray, t: float, dt: float, memory: np.ndarray,
            err: np.ndarray) -> bool:  # pragma: no cover - compiled
    """Integrate the FMU from ``t`` to ``t + dt`` with the inputs held; False with
    ``err`` filled if CVode, a callback or an FMI call failed.

    CVode restarts first where ``memory[M_RESTART]`` asks for it; it is stopped at
    a time event, and every event (time, state, or asked for by
    ``fmi2CompletedIntegratorStep``) is handled before it goes on. A time event
    within rounding of the period's end (``math.isclose``, as fmpy's loop has it) is
    handled at the period's end, with the FMU's time set to the announced event
    time.
    """
    c, nx = h[COMP], np.int64(h[ME_NX])
    px = h[CV_PX]
    callback = doubles(h[ME_ERR], 4)
    callback[:] = 0.0
    end, time = t + dt, t
    if memory[M_RESTART] != 0.0:
        if not _restart(h, time, err):
            return False
        memory[M_RESTART] = 0.0
    tret = memory.ctypes.data + 8 * M_TRET
    flags = memory.ctypes.data + 8 * M_FLAGS
    step_flags = int32s(flags, 2)
    while True:
        target = end
        if memory[M_EVENT_DEFINED] != 0.0 and time < memory[M_EVENT_TIME] < end:
            target = memory[M_EVENT_TIME]
        if nx > 0:
            st = call3(h[ME_GET_X], c, px, nx)
            if failed(st):
                return record(err, st, F_GET_X, 0)
        if target - time <= _TOO_CLOSE * max(abs(time), abs(target)):
            memory[M_TRET], flag = target, np.int32(0)    # a rounding away: arrived
        else:
            flag = call5(h[CV_CVODE], h[CV_MEM], target, h[CV_X], tret, _CV_NORMAL)
        if callback[1] != 0.0:
            err[:] = callback
            return False
        if flag < 0:
            return record(err, flag, F_INTEGRATOR, I_CVODE)
        if nx > 0:
            st = call3(h[ME_SET_X], c, px, nx)
            if failed(st):
                return record(err, st, F_SET_X, 0)
        time = memory[M_TRET]
        st = call2(h[ME_SET_TIME], c, time)
        if failed(st):
            return record(err, st, F_INTEGRATOR, 0)
        step_event = False
        if h[ME_COMPLETED] != 0:
            step_flags[0], step_flags[1] = 0, 0
            st = call4(h[ME_COMPLETED], c, ONE32, flags, flags + 4)
            if failed(st):
                return record(err, st, F_EVENT, 0)
            if step_flags[1] != 0:
                return record(err, np.int32(-1), F_ME_TERMINATE, 1)
            step_event = step_flags[0] != 0
        time_event = memory[M_EVENT_DEFINED] != 0.0 and _close(time, memory[M_EVENT_TIME],
                                                              1e-9, 0.0)
        if flag > 0 or step_event or time_event:
            if time_event and time < memory[M_EVENT_TIME]:
                # due a rounding later (the plant's clock adds dt): the event is at the
                # time the FMU announced, which it may compare exactly
                time = memory[M_EVENT_TIME]
                st = call2(h[ME_SET_TIME], c, time)
                if failed(st):
                    return record(err, st, F_INTEGRATOR, 0)
            memory[M_EVENTS] += 1.0
            st = call1(h[ME_ENTER_EVENT], c)
            if failed(st):
                return record(err, st, F_EVENT_MODE, 0)
            if not event_iteration(h, memory, err):
                return False
            st = call1(h[ME_ENTER_CT], c)
            if failed(st):
                return record(err, st, F_CT_MODE, 0)
            if not _restart(h, time, err):
                return False
        if time >= end or _close(time, end, 1e-12, 1e-14):
            break
    if time != end:
        st = call2(h[ME_SET_TIME], c, end)
        if failed(st):
            return record(err, st, F_INTEGRATOR, 0)
    return True


def _address(function: Any) -> int:
    return int(ctypes.cast(function, ctypes.c_void_p).value or 0)


class CVodeSolver:
    """CVode's memory for one FMU instance, set up as fmpy's
    :class:`~fmpy.sundials.CVodeSolver` sets it up, with compiled callbacks.

    BDF, the states' nominal values times the relative tolerance as absolute
    tolerances, a dense linear solver, no largest step, ``max_steps`` steps
    per period at most, ``nz`` event indicators. Fills the ``CV_*`` slots of
    ``handle`` (which must stay alive, unmoved, as long as the solver) and
    makes it CVode's user data.

    Parameters
    ----------
    handle : ndarray of int64
        The driver's handle, with the ``ME_*`` slots filled.
    nx, nz : int
        Continuous states and event indicators of the FMU.
    tolerance : float
        Relative tolerance.
    start : float
        Start time.
    get_x, get_nominals : callable
        ``(buffer, n)``: the FMU's continuous states and their nominal values
        into a ctypes double buffer (fmpy's bound FMU functions).
    max_steps : int
        Most internal steps per call of CVode.
    """

    def __init__(self, handle: np.ndarray, nx: int, nz: int, tolerance: float, start: float,
                 get_x: Callable[[Any, int], Any], get_nominals: Callable[[Any, int], Any],
                 max_steps: int = 100_000) -> None:
        from fmpy import sundials as sd
        from fmpy.sundials.libraries import sundials_core, sundials_cvode

        self._sd = sd
        self.error_info: tuple[int, str, str] | None = None
        n = max(nx, 1)
        self.sunctx = sd.SUNContext()
        self._check(sd.SUNContext_Create(sd.SUN_COMM_NULL, ctypes.byref(self.sunctx)))
        self.x = sd.N_VNew_Serial(n, self.sunctx)
        self.abstol = sd.N_VNew_Serial(n, self.sunctx)
        px, pabstol = sd.NV_DATA_S(self.x), sd.NV_DATA_S(self.abstol)
        x, abstol = np.ctypeslib.as_array(px, (n,)), np.ctypeslib.as_array(pabstol, (n,))
        if nx == 0:
            x[:], abstol[:] = 1.0, 1.0
        else:
            get_x(px, nx)
            get_nominals(pabstol, nx)
        abstol *= tolerance
        self.cvode_mem = sd.CVodeCreate(sd.CV_BDF, self.sunctx)
        self.A: Any = None
        self.LS: Any = None
        self._check(sd.CVodeInit(self.cvode_mem, sd.CVRhsFn(_rhs.address), start, self.x))
        self._check(sd.CVodeSVtolerances(self.cvode_mem, tolerance, self.abstol))
        self._check(sd.CVodeRootInit(self.cvode_mem, nz, sd.CVRootFn(_roots.address)))
        self.A = sd.SUNDenseMatrix(n, n, self.sunctx)
        self.LS = sd.SUNLinSol_Dense(self.x, self.A, self.sunctx)
        self._check(sd.CVodeSetLinearSolver(self.cvode_mem, self.LS, self.A))
        self._check(sd.CVodeSetMaxStep(self.cvode_mem, math.inf))
        self._check(sd.CVodeSetMaxNumSteps(self.cvode_mem, max_steps))
        self._check(sd.CVodeSetNoInactiveRootWarn(self.cvode_mem))
        self._handler = sd.SUNErrHandlerFn(self._on_error)
        self._check(sd.SUNContext_PushErrHandler(self.sunctx, self._handler, None))
        set_user_data = sundials_cvode.CVodeSetUserData
        set_user_data.argtypes, set_user_data.restype = [ctypes.c_void_p, ctypes.c_void_p], \
            ctypes.c_int
        self._check(set_user_data(self.cvode_mem, handle.ctypes.data))
        handle[CV_MEM] = _address(self.cvode_mem)
        handle[CV_X] = _address(self.x)
        handle[CV_PX] = _address(px)
        handle[CV_CVODE], handle[CV_REINIT] = _address(sd.CVode), _address(sd.CVodeReInit)
        handle[CV_ARRAY] = _address(sundials_core.N_VGetArrayPointer)

    def _on_error(self, line: int, func: bytes, file: bytes, msg: bytes, code: int,
                  user_data: Any, sunctx: Any) -> None:
        self.error_info = (int(code), (func or b"").decode("utf-8", "replace"),
                           (msg or b"").decode("utf-8", "replace"))

    @staticmethod
    def _check(flag: int) -> None:
        if flag != 0:
            raise RuntimeError(f"setting up CVode failed (flag {flag})")

    def message(self, flag: int) -> str:
        """CVode's last error message, for the failure flag ``flag``."""
        if self.error_info is None:
            return f"CVode returned flag {flag}"
        code, func, msg = self.error_info
        return f"CVode error (code {code}) in {func}: {msg}"

    def close(self) -> None:
        """Free CVode's memory, the linear solver, the matrix, the vectors, the context
        (idempotent)."""
        sd, self._sd = getattr(self, "_sd", None), None
        if sd is None:
            return
        from fmpy.sundials.libraries import sundials_core as core

        def free(name: str, *args: Any) -> None:
            function = getattr(core, name)
            function.argtypes, function.restype = [ctypes.c_void_p] * len(args), None
            function(*args)

        if getattr(self, "cvode_mem", None):
            sd.CVodeFree(ctypes.byref(ctypes.c_void_p(self.cvode_mem)))
        if self.LS is not None:
            free("SUNLinSolFree", self.LS)
        if self.A is not None:
            free("SUNMatDestroy", self.A)
        free("N_VDestroy", self.abstol)
        free("N_VDestroy", self.x)
        free("SUNContext_Free", ctypes.byref(self.sunctx))
