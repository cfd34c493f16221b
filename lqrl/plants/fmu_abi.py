"""The binary interface between compiled code and an FMU: handle slots, failure
codes, and calls through C function pointers.

A plant describes its FMU to compiled code with one ``int64`` array, the
*handle* (the slots below): the instance, the functions' addresses, the
addresses and counts of the value-reference buffers it owns, and one
``(setter, value references, count, values)`` quadruple per parameter type.
A model-exchange driver fills the ``ME_*``/``CV_*`` slots of its own handle
(its integrator's callbacks read it) and the plant's handle copies them.
The buffers and the library stay alive as long as the plant is open; a closed
plant refuses to hand out a handle.

A failure is recorded in a float64 array ``err``: status, code (``F_*``, the
FMI function in ``FUNCTIONS``), index, value.

Pointers are passed as 64-bit integers (the same register as a pointer on
the 64-bit platforms FMUs are built for), ``int``/``fmi3Boolean`` arguments
as 32-bit integers holding 0 or 1, and each FMI function returns its status
as a 32-bit integer.
"""

from __future__ import annotations

from typing import Any

import lqrl._numba_cache  # noqa: F401  (first: points numba's cache, see there)

# isort: split
import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

__all__ = ["CVODE", "DOPRI5", "FMI2", "FMI3", "FUNCTIONS", "I_CVODE", "I_NOMINALS",
           "I_TIME_EVENT", "ME2", "ME_FAILURES", "ME_SLOTS", "OK", "ONE32", "PARAMS",
           "TAKEN_TOLERANCE", "ZERO32", "call1", "call2", "call3", "call4", "call5", "call6",
           "call8", "doubles", "failed", "int32s", "int64s", "pointer1", "record", "values"]

#: Handle kinds: FMI 2.0 and 3.0 co-simulation, FMI 2.0 model exchange.
FMI2, FMI3, ME2 = 0, 1, 2
# handle slots
KIND, COMP, SET_REAL, GET_REAL, DO_STEP, RESET, SETUP, ENTER, EXIT = range(9)
U_VR, NU, X_VR, NX, H_VR, NH, XS_VR, HS_VR, N, HIDDEN_PARAMS, NPARAM = range(9, 20)
#: Model exchange (kind ``ME2``): fmi2SetTime, fmi2SetContinuousStates,
#: fmi2GetContinuousStates, fmi2GetDerivatives, the number of continuous states,
#: fmi2CompletedIntegratorStep (0 if not needed), and the slot where the indices of
#: the plant's states in the continuous-state vector start (after the parameters).
ME_SET_TIME, ME_SET_X, ME_GET_X, ME_GET_DX, ME_NX, ME_COMPLETED, ME_INDEX = range(20, 27)
#: Model exchange, continued: the integrator (``DOPRI5`` or ``CVODE``),
#: fmi2GetEventIndicators and their number, fmi2EnterEventMode,
#: fmi2NewDiscreteStates, fmi2EnterContinuousTimeMode,
#: fmi2GetNominalsOfContinuousStates, and the address of the failure record
#: (float64 ``[status, code, index, value]``) the integrator's callbacks fill.
(ME_INTEGRATOR, ME_GET_Z, ME_NZ, ME_ENTER_EVENT, ME_NEW_STATES, ME_ENTER_CT, ME_NOMINALS,
 ME_ERR) = range(27, 35)
#: CVode (``ME_INTEGRATOR == CVODE``): its memory, its state vector (an
#: ``N_Vector``) and that vector's data, and the addresses of ``CVode``,
#: ``CVodeReInit`` and ``N_VGetArrayPointer``.
CV_MEM, CV_X, CV_PX, CV_CVODE, CV_REINIT, CV_ARRAY = range(35, 41)
#: The slots a model-exchange driver fills (the plant's handle copies them).
ME_SLOTS = (*range(ME_SET_TIME, ME_INDEX), *range(ME_INTEGRATOR, CV_ARRAY + 1))
#: The address of the plant's buffer of the input values last applied (float64, NU).
U_LAST = 41
#: First slot of the parameter quadruples (setter, value references, count, values).
PARAMS = 42
#: A model-exchange driver's *memory* (float64), shared by its Python side and
#: compiled code: CVode must restart at the next period (1) or not (0); the relative
#: tolerance; a time event defined (0/1) and its time; CVode's returned time; the
#: number of events handled; the ``fmi2EventInfo`` of the last
#: ``fmi2NewDiscreteStates`` (32 bytes) and the two flags of
#: ``fmi2CompletedIntegratorStep`` (8 bytes); Dormand-Prince's step size (0: start
#: afresh) and its absolute tolerances (one per continuous state, from ``M_ATOL``).
M_RESTART, M_TOL, M_EVENT_DEFINED, M_EVENT_TIME, M_TRET, M_EVENTS, M_INFO = range(7)
M_FLAGS, M_STEP, M_ATOL = M_INFO + 4, M_INFO + 5, M_INFO + 6
#: Model-exchange integrators (slot ``ME_INTEGRATOR``).
DOPRI5, CVODE = 0, 1
#: Status codes ``err[1]`` names: the FMI function that failed (``FUNCTIONS``).
OK, F_SET_INPUT, F_DO_STEP, F_GET_STATE, F_RESET, F_SETUP, F_ENTER, F_EXIT = range(8)
F_SET_PARAM, F_SET_START, F_GET_HIDDEN, F_NONFINITE, F_TERMINATE = range(8, 13)
F_DERIVATIVES, F_SET_X, F_GET_X, F_INTEGRATOR, F_EVENT = range(13, 18)
#: Failures of :func:`table_cs`: getting or restoring the FMU state, and an FMU that
#: did not take the initial state (``err[2]``: the state's index, ``err[3]``: its value).
F_GET_FMU_STATE, F_SET_FMU_STATE, F_NOT_TAKEN = range(18, 21)
#: Failures of model exchange's event handling: entering event mode, the discrete
#: states' update, entering continuous-time mode, the event indicators, and an FMU
#: that asked to terminate (``err[2]``: 0 in fmi2NewDiscreteStates, 1 in
#: fmi2CompletedIntegratorStep).
F_EVENT_MODE, F_NEW_STATES, F_CT_MODE, F_INDICATORS, F_ME_TERMINATE = range(21, 26)
#: The failure codes of model exchange's integrators and event handling (the
#: driver's ``failure`` names them).
ME_FAILURES = (F_DERIVATIVES, F_SET_X, F_GET_X, F_INTEGRATOR, F_EVENT, F_EVENT_MODE,
               F_NEW_STATES, F_CT_MODE, F_INDICATORS, F_ME_TERMINATE)
#: ``err[2]`` of an ``F_INTEGRATOR`` failure: with a negative status, 0-2 are
#: Dormand-Prince's (a non-finite error estimate, a step size too small, too many
#: steps), ``I_CVODE`` CVode's own failure (the status is its flag) and
#: ``I_TIME_EVENT`` a time event Dormand-Prince cannot integrate; with an FMI
#: status, 0 is fmi2SetTime and ``I_NOMINALS`` fmi2GetNominalsOfContinuousStates.
I_CVODE, I_TIME_EVENT, I_NOMINALS = 3, 4, 5
#: The FMI function (without the ``fmi2``/``fmi3`` prefix) of each failure code.
FUNCTIONS = ("", "SetReal", "DoStep", "GetReal", "Reset", "SetupExperiment",
             "EnterInitializationMode", "ExitInitializationMode", "Set", "SetReal",
             "GetReal", "GetReal", "DoStep", "GetDerivatives", "SetContinuousStates",
             "GetContinuousStates", "", "CompletedIntegratorStep", "GetFMUstate",
             "SetFMUstate", "GetReal", "EnterEventMode", "NewDiscreteStates",
             "EnterContinuousTimeMode", "GetEventIndicators", "")
#: Relative difference allowed between a row's state and the state read after its
#: initialisation (:class:`~lqrl.plants.FMUPlant`'s reset allows the same).
TAKEN_TOLERANCE = 1e-9


def _calling(bits: int) -> Any:
    """The code generator of a call of the function at the address ``args[0]`` with
    ``args[1:]``, returning a ``bits``-bit integer (a status, or a pointer)."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        from llvmlite import ir

        argtys = [context.get_value_type(t) for t in signature.args[1:]]
        fn = builder.inttoptr(args[0], ir.FunctionType(ir.IntType(bits), argtys).as_pointer())
        return builder.call(fn, args[1:])

    return codegen


_codegen, _pointer_codegen = _calling(32), _calling(64)


@intrinsic
def call1(typingctx, f, a):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """``f(a)`` for a C function pointer ``f`` (int64) returning an int32 status."""
    return types.int32(f, a), _codegen


@intrinsic
def call2(typingctx, f, a, b):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """``f(a, b)``."""
    return types.int32(f, a, b), _codegen


@intrinsic
def call3(typingctx, f, a, b, c):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``f(a, b, c)``."""
    return types.int32(f, a, b, c), _codegen


@intrinsic
def call4(typingctx, f, a, b, c, d):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``f(a, b, c, d)``."""
    return types.int32(f, a, b, c, d), _codegen


@intrinsic
def call5(typingctx, f, a, b, c, d, e):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``f(a, b, c, d, e)``."""
    return types.int32(f, a, b, c, d, e), _codegen


@intrinsic
def call6(typingctx, f, a, b, c, d, e, g):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``f(a, b, c, d, e, g)``."""
    return types.int32(f, a, b, c, d, e, g), _codegen


@intrinsic
def call8(typingctx, f, a, b, c, d, e, g, i, j):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``f(a, b, c, d, e, g, i, j)``."""
    return types.int32(f, a, b, c, d, e, g, i, j), _codegen


@intrinsic
def pointer1(typingctx, f, a):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """``f(a)`` for a C function ``f`` returning a pointer (as an int64)."""
    return types.int64(f, a), _pointer_codegen


@intrinsic
def _voidptr(typingctx, address):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The int64 ``address`` as a ``void *`` (for :func:`numba.carray`)."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.inttoptr(args[0], context.get_value_type(types.voidptr))

    return types.voidptr(types.int64), codegen


@numba.njit(cache=True)
def doubles(address: int, n: int) -> np.ndarray:  # pragma: no cover - compiled
    """The ``n`` float64 values at ``address`` as an array (no copy)."""
    return numba.carray(_voidptr(address), n, np.float64)


@numba.njit(cache=True)
def int32s(address: int, n: int) -> np.ndarray:  # pragma: no cover - compiled
    """The ``n`` int32 values at ``address`` as an array (no copy)."""
    return numba.carray(_voidptr(address), n, np.int32)


@numba.njit(cache=True)
def int64s(address: int, n: int) -> np.ndarray:  # pragma: no cover - compiled
    """The ``n`` int64 values at ``address`` as an array (no copy)."""
    return numba.carray(_voidptr(address), n, np.int64)


ZERO32 = np.int32(0)
ONE32 = np.int32(1)


@numba.njit(cache=True)
def failed(status: np.int32) -> bool:  # pragma: no cover - compiled
    """fmpy's rule: a status above Warning (Discard, Error, Fatal, Pending) is an error."""
    return status > 1


@numba.njit(cache=True)
def values(h: np.ndarray, fn: int, vr: int, n: int,
           data: int) -> np.int32:  # pragma: no cover - compiled
    """``fmi2Set/GetX(c, vr, n, values)`` or ``fmi3Set/GetX(c, vr, n, values, n)``."""
    if h[KIND] != FMI3:
        return call4(fn, h[COMP], vr, np.int64(n), data)
    return call5(fn, h[COMP], vr, np.int64(n), data, np.int64(n))


@numba.njit(cache=True)
def record(err: np.ndarray, status: np.int32, code: int, index: int,
           value: float = 0.0) -> bool:  # pragma: no cover - compiled
    """Record a failure in ``err`` (float64: status, code, index, value); False."""
    err[0], err[1], err[2], err[3] = status, code, index, value
    return False
