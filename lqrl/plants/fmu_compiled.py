"""An FMU's step in compiled code: its C functions called from numba.

:class:`~lqrl.plants.fmu.FMUPlant` makes each step through fmpy's Python
wrappers. For a co-simulation FMU (FMI 2.0 or 3.0) whose variables map one to
one onto the plant's vectors (no ``observe``/``actuate``), the same calls —
``fmi2SetReal``, ``fmi2DoStep``, ``fmi2GetReal``, and the re-initialisation at
a clipped state (``fmi2Reset``, the parameters, the start values,
``fmi2SetupExperiment``, ``fmi2EnterInitializationMode``,
``fmi2ExitInitializationMode``; the FMI 3.0 ones likewise) — can be made
from compiled code through the function pointers of the library fmpy loaded.
:func:`step` is that step, in the order the Python plant makes its calls, so
the two give the same numbers; the compiled learning loop
(:func:`lqrl.learning.kernels.run_segment_fmu`) and the plant's batch step
call it.

A plant describes its FMU to the compiled code with one ``int64`` array, the
*handle* (the slots below): the instance, the functions' addresses, the
addresses and counts of the value-reference buffers it owns, and one
``(setter, value references, count, values)`` quadruple per parameter type.
The buffers and the library stay alive as long as the plant is open; a closed
plant refuses to hand out a handle.

Pointers are passed as 64-bit integers (the same register as a pointer on
the 64-bit platforms FMUs are built for), ``int``/``fmi3Boolean`` arguments
as 32-bit integers holding 0 or 1, and each FMI function returns its status
as a 32-bit integer.
"""

from __future__ import annotations

import os

import platformdirs

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(platformdirs.user_cache_dir("lqrl"),
                                                      "numba"))

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

__all__ = ["FMI2", "FMI3", "FUNCTIONS", "ME2", "OK", "after_period", "batch", "fail",
           "initialise", "integrate", "levels_me", "read_state", "step", "table_cs"]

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
#: First slot of the parameter quadruples (setter, value references, count, values).
PARAMS = 27
#: Status codes ``err[1]`` names: the FMI function that failed (``FUNCTIONS``).
OK, F_SET_INPUT, F_DO_STEP, F_GET_STATE, F_RESET, F_SETUP, F_ENTER, F_EXIT = range(8)
F_SET_PARAM, F_SET_START, F_GET_HIDDEN, F_NONFINITE, F_TERMINATE = range(8, 13)
F_DERIVATIVES, F_SET_X, F_GET_X, F_INTEGRATOR, F_EVENT = range(13, 18)
#: Failures of :func:`table_cs`: getting or restoring the FMU state, and an FMU that
#: did not take the initial state (``err[2]``: the state's index, ``err[3]``: its value).
F_GET_FMU_STATE, F_SET_FMU_STATE, F_NOT_TAKEN = range(18, 21)
#: The FMI function (without the ``fmi2``/``fmi3`` prefix) of each failure code.
FUNCTIONS = ("", "SetReal", "DoStep", "GetReal", "Reset", "SetupExperiment",
             "EnterInitializationMode", "ExitInitializationMode", "Set", "SetReal",
             "GetReal", "GetReal", "DoStep", "GetDerivatives", "SetContinuousStates",
             "GetContinuousStates", "", "CompletedIntegratorStep", "GetFMUstate",
             "SetFMUstate", "GetReal")
#: Relative difference allowed between a row's state and the state read after its
#: initialisation (:class:`~lqrl.plants.FMUPlant`'s reset allows the same).
TAKEN_TOLERANCE = 1e-9

# Dormand-Prince 5(4) (Hairer, Norsett, Wanner, Solving ODEs I, table 5.2)
_C2, _C3, _C4, _C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
_A21 = 1 / 5
_A31, _A32 = 3 / 40, 9 / 40
_A41, _A42, _A43 = 44 / 45, -56 / 15, 32 / 9
_A51, _A52, _A53, _A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
_A61, _A62, _A63, _A64, _A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
_B1, _B3, _B4, _B5, _B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
# the error: 5th- minus 4th-order weights
_E1, _E3, _E4 = 71 / 57600, -71 / 16695, 71 / 1920
_E5, _E6, _E7 = -17253 / 339200, 22 / 525, -1 / 40
#: Most integration steps in one sampling period.
MAX_STEPS = 100_000


def _codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
    """Call the function at the address ``args[0]`` with ``args[1:]``; an int32 back."""
    from llvmlite import ir

    argtys = [context.get_value_type(t) for t in signature.args[1:]]
    fn = builder.inttoptr(args[0], ir.FunctionType(ir.IntType(32), argtys).as_pointer())
    return builder.call(fn, args[1:])


@intrinsic
def _call1(typingctx, f, a):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """``f(a)`` for a C function pointer ``f`` (int64) returning an int32 status."""
    return types.int32(f, a), _codegen


@intrinsic
def _call2(typingctx, f, a, b):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """``f(a, b)``."""
    return types.int32(f, a, b), _codegen


@intrinsic
def _call3(typingctx, f, a, b, c):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``f(a, b, c)``."""
    return types.int32(f, a, b, c), _codegen


@intrinsic
def _call4(typingctx, f, a, b, c, d):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``f(a, b, c, d)``."""
    return types.int32(f, a, b, c, d), _codegen


@intrinsic
def _call5(typingctx, f, a, b, c, d, e):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``f(a, b, c, d, e)``."""
    return types.int32(f, a, b, c, d, e), _codegen


@intrinsic
def _call6(typingctx, f, a, b, c, d, e, g):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``f(a, b, c, d, e, g)``."""
    return types.int32(f, a, b, c, d, e, g), _codegen


@intrinsic
def _call8(typingctx, f, a, b, c, d, e, g, i, j):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``f(a, b, c, d, e, g, i, j)``."""
    return types.int32(f, a, b, c, d, e, g, i, j), _codegen


_ZERO32 = np.int32(0)
_ONE32 = np.int32(1)


@numba.njit(cache=True)
def _failed(status: np.int32) -> bool:  # pragma: no cover - compiled
    """fmpy's rule: a status above Warning (Discard, Error, Fatal, Pending) is an error."""
    return status > 1


@numba.njit(cache=True)
def _values(h: np.ndarray, fn: int, vr: int, n: int,
            values: int) -> np.int32:  # pragma: no cover - compiled
    """``fmi2Set/GetX(c, vr, n, values)`` or ``fmi3Set/GetX(c, vr, n, values, n)``."""
    if h[KIND] == FMI2:
        return _call4(fn, h[COMP], vr, np.int64(n), values)
    return _call5(fn, h[COMP], vr, np.int64(n), values, np.int64(n))


@numba.njit(cache=True)
def _fail(err: np.ndarray, status: np.int32, code: int, index: int,
          value: float = 0.0) -> bool:  # pragma: no cover - compiled
    """Record a failure in ``err`` (float64: status, code, index, value); False."""
    err[0], err[1], err[2], err[3] = status, code, index, value
    return False


@numba.njit(cache=True)
def initialise(h: np.ndarray, start: np.ndarray, hidden: np.ndarray,
               hidden_start: np.ndarray, t: float, carry: bool,
               err: np.ndarray) -> bool:  # pragma: no cover - compiled
    """Re-initialise the FMU at the state ``start`` and time ``t``, as the plant does.

    With ``carry`` the hidden states are read into ``hidden`` first and set
    again; without, ``hidden`` takes ``hidden_start``. False (and ``err``
    filled) if an FMI call failed.
    """
    nh = h[NH]
    if nh > 0:
        if carry:
            st = _values(h, h[GET_REAL], h[H_VR], nh, hidden.ctypes.data)
            if _failed(st):
                return _fail(err, st, F_GET_HIDDEN, 0)
        else:
            for i in range(nh):
                hidden[i] = hidden_start[i]
    st = _call1(h[RESET], h[COMP])
    if _failed(st):
        return _fail(err, st, F_RESET, 0)
    for p in range(h[NPARAM]):
        q = PARAMS + 4 * p
        st = _values(h, h[q], h[q + 1], h[q + 2], h[q + 3])
        if _failed(st):
            return _fail(err, st, F_SET_PARAM, p)
    st = _values(h, h[SET_REAL], h[XS_VR], h[N], start.ctypes.data)
    if _failed(st):
        return _fail(err, st, F_SET_START, 0)
    if nh > 0 and (carry or h[HIDDEN_PARAMS] == 0):
        st = _values(h, h[SET_REAL], h[HS_VR], nh, hidden.ctypes.data)
        if _failed(st):
            return _fail(err, st, F_SET_START, 0)
    if h[KIND] == FMI2:
        st = _call6(h[SETUP], h[COMP], _ZERO32, 0.0, t, _ZERO32, 0.0)
        if _failed(st):
            return _fail(err, st, F_SETUP, 0)
    st = _call6(h[ENTER], h[COMP], _ZERO32, 0.0, t, _ZERO32, 0.0) if h[KIND] == FMI3 else (
        _call1(h[ENTER], h[COMP]))
    if _failed(st):
        return _fail(err, st, F_ENTER, 0)
    st = _call1(h[EXIT], h[COMP])
    if _failed(st):
        return _fail(err, st, F_EXIT, 0)
    return True


@numba.njit(cache=True)
def _derivatives(h: np.ndarray, t: float, x: np.ndarray, dx: np.ndarray,
                 err: np.ndarray) -> bool:  # pragma: no cover - compiled
    """``dx = f(t, x)`` of a model-exchange FMU (time, states, derivatives)."""
    c, nx = h[COMP], np.int64(h[ME_NX])
    st = _call2(h[ME_SET_TIME], c, t)
    if _failed(st):
        return _fail(err, st, F_INTEGRATOR, 0)
    st = _call3(h[ME_SET_X], c, x.ctypes.data, nx)
    if _failed(st):
        return _fail(err, st, F_SET_X, 0)
    st = _call3(h[ME_GET_DX], c, dx.ctypes.data, nx)
    if _failed(st):
        return _fail(err, st, F_DERIVATIVES, 0)
    return True


@numba.njit(cache=True)
def integrate(h: np.ndarray, t0: float, dt: float, rtol: float, atol: np.ndarray,
              memory: np.ndarray, k: np.ndarray, err: np.ndarray) -> bool:  # pragma: no cover
    """Integrate a model-exchange FMU without events from ``t0`` to ``t0 + dt``.

    Dormand-Prince 5(4) with error control (``|e_i| <= atol_i + rtol
    max(|x_i|, |x_i'|)`` in the RMS norm), the usual step-size controller
    (safety 0.9, factors within [0.2, 5]) and first-same-as-last stages; the
    step size proposed at the end of a period starts the next one
    (``memory[0]``, 0: start with ``dt / 10``). ``k`` (9, nx) is scratch: the
    seven stages, the state and the trial state. Calls
    ``fmi2CompletedIntegratorStep`` after each accepted step where the FMU
    needs it (an event it asks for is a failure: events need CVode). Leaves
    the FMU at ``t0 + dt`` with the final state set.
    """
    c, nx = h[COMP], h[ME_NX]
    x, y = k[7], k[8]
    st = _call3(h[ME_GET_X], c, x.ctypes.data, np.int64(nx))
    if _failed(st):
        return _fail(err, st, F_GET_X, 0)
    end = t0 + dt
    hs = memory[0] if memory[0] > 0.0 else dt / 10.0
    t = t0
    if not _derivatives(h, t, x, k[0], err):
        return False
    flags = np.zeros(8, dtype=np.uint8)
    for _ in range(MAX_STEPS):
        last = t + hs >= end - 1e-12 * dt
        step_h = end - t if last else hs
        for i in range(nx):
            y[i] = x[i] + step_h * _A21 * k[0, i]
        if not _derivatives(h, t + _C2 * step_h, y, k[1], err):
            return False
        for i in range(nx):
            y[i] = x[i] + step_h * (_A31 * k[0, i] + _A32 * k[1, i])
        if not _derivatives(h, t + _C3 * step_h, y, k[2], err):
            return False
        for i in range(nx):
            y[i] = x[i] + step_h * (_A41 * k[0, i] + _A42 * k[1, i] + _A43 * k[2, i])
        if not _derivatives(h, t + _C4 * step_h, y, k[3], err):
            return False
        for i in range(nx):
            y[i] = x[i] + step_h * (_A51 * k[0, i] + _A52 * k[1, i] + _A53 * k[2, i]
                                    + _A54 * k[3, i])
        if not _derivatives(h, t + _C5 * step_h, y, k[4], err):
            return False
        for i in range(nx):
            y[i] = x[i] + step_h * (_A61 * k[0, i] + _A62 * k[1, i] + _A63 * k[2, i]
                                    + _A64 * k[3, i] + _A65 * k[4, i])
        if not _derivatives(h, t + step_h, y, k[5], err):
            return False
        for i in range(nx):
            y[i] = x[i] + step_h * (_B1 * k[0, i] + _B3 * k[2, i] + _B4 * k[3, i]
                                    + _B5 * k[4, i] + _B6 * k[5, i])
        t_new = end if last else t + step_h
        if not _derivatives(h, t_new, y, k[6], err):
            return False
        total = 0.0
        for i in range(nx):
            e = step_h * (_E1 * k[0, i] + _E3 * k[2, i] + _E4 * k[3, i] + _E5 * k[4, i]
                          + _E6 * k[5, i] + _E7 * k[6, i])
            scale = atol[i] + rtol * max(abs(x[i]), abs(y[i]))
            total += (e / scale) ** 2
        norm = np.sqrt(total / max(nx, 1))
        if not np.isfinite(norm):
            return _fail(err, np.int32(-1), F_INTEGRATOR, 0)
        factor = 5.0 if norm == 0.0 else min(5.0, max(0.2, 0.9 * norm ** -0.2))
        if norm <= 1.0:
            t = t_new
            for i in range(nx):
                x[i] = y[i]
                k[0, i] = k[6, i]
            if h[ME_COMPLETED] != 0:
                st = _call4(h[ME_COMPLETED], c, _ONE32, flags.ctypes.data,
                            flags.ctypes.data + 4)
                if _failed(st):
                    return _fail(err, st, F_EVENT, 0)
                if flags[0] != 0 or flags[4] != 0:
                    return _fail(err, np.int32(-1), F_EVENT, 1)
            if not last or step_h >= hs:
                hs = step_h * factor
            if last:
                break
        else:
            hs = step_h * factor
        if hs < 1e-14 * dt:
            return _fail(err, np.int32(-1), F_INTEGRATOR, 1)
    else:
        return _fail(err, np.int32(-1), F_INTEGRATOR, 2)
    memory[0] = hs
    st = _call2(h[ME_SET_TIME], c, end)
    if _failed(st):
        return _fail(err, st, F_INTEGRATOR, 0)
    st = _call3(h[ME_SET_X], c, x.ctypes.data, np.int64(nx))
    if _failed(st):
        return _fail(err, st, F_SET_X, 0)
    return True


@numba.njit(cache=True)
def read_state(h: np.ndarray, raw: np.ndarray, err: np.ndarray) -> bool:  # pragma: no cover
    """The state variables' values into ``raw`` (``fmi2GetReal``/``fmi3GetFloat64``)."""
    st = _values(h, h[GET_REAL], h[X_VR], h[NX], raw.ctypes.data)
    if _failed(st):
        return _fail(err, st, F_GET_STATE, 0)
    return True


@numba.njit(cache=True)
def fail(err: np.ndarray, code: int, index: int, value: float) -> bool:  # pragma: no cover
    """Record a failure the caller found (status 0) in ``err``; False."""
    return _fail(err, np.int32(0), code, index, value)


@numba.njit(cache=True)
def after_period(err: np.ndarray) -> bool:  # pragma: no cover - compiled
    """Whether the failure in ``err`` came after the period was made (in the
    re-initialisation or the write of a clipped state), when the plant's clock has
    already moved on."""
    code = err[1]
    return (F_RESET <= code <= F_GET_HIDDEN) or (code in (F_GET_X, F_SET_X) and err[2] == 1)


@numba.njit(cache=True)
def step(h: np.ndarray, u: np.ndarray, t: float, dt: float, x_low: np.ndarray,
         x_high: np.ndarray, raw: np.ndarray, flags: np.ndarray, hidden: np.ndarray,
         hidden_start: np.ndarray, memory: np.ndarray, k: np.ndarray, out: np.ndarray,
         err: np.ndarray) -> bool:  # pragma: no cover - compiled
    """One sampling period from time ``t`` with the input values ``u`` held.

    The next state, clipped to ``[x_low, x_high]``, goes to ``out``; where the
    clipping changed it the FMU is re-initialised there at ``t + dt`` (hidden
    states carried over). ``raw`` (nx) receives the values read, ``flags``
    (4 bytes, FMI 3.0) the flags of ``fmi3DoStep``, with 8 more bytes for its
    last successful time. Model exchange (kind ``ME2``): :func:`integrate` over
    the period (``memory``: its step size, relative tolerance and absolute
    tolerances; ``k`` its scratch), and a clipped state written into the
    continuous-state vector. False with ``err`` filled if a call failed, the
    FMU asked to terminate or a state is not finite (``err[2]``: its index).
    """
    st = _values(h, h[SET_REAL], h[U_VR], h[NU], u.ctypes.data)
    if _failed(st):
        return _fail(err, st, F_SET_INPUT, 0)
    if h[KIND] == ME2:
        if not integrate(h, t, dt, memory[1], memory[2:], memory, k, err):
            return False
        st = np.int32(0)
    elif h[KIND] == FMI2:
        st = _call4(h[DO_STEP], h[COMP], t, dt, _ONE32)
    else:
        base = flags.ctypes.data
        st = _call8(h[DO_STEP], h[COMP], t, dt, _ONE32, base, base + 1, base + 2, base + 8)
    if _failed(st):
        return _fail(err, st, F_DO_STEP, 0)
    if h[KIND] == FMI3 and flags[1] != 0:
        return _fail(err, np.int32(-1), F_TERMINATE, 0)
    nx = h[NX]
    st = _values(h, h[GET_REAL], h[X_VR], nx, raw.ctypes.data)
    if _failed(st):
        return _fail(err, st, F_GET_STATE, 0)
    clipped = False
    for i in range(nx):
        v = raw[i]
        if not (x_low[i] <= v <= x_high[i]):
            if not np.isfinite(v):
                return _fail(err, np.int32(0), F_NONFINITE, i, v)
            v = x_low[i] if v < x_low[i] else x_high[i]
            clipped = True
        out[i] = v
    if clipped and h[KIND] == ME2:
        x = k[7]
        c, n = h[COMP], np.int64(h[ME_NX])
        st = _call3(h[ME_GET_X], c, x.ctypes.data, n)
        if _failed(st):
            return _fail(err, st, F_GET_X, 1)        # index 1: after the period
        for i in range(nx):
            x[h[h[ME_INDEX] + i]] = out[i]
        st = _call3(h[ME_SET_X], c, x.ctypes.data, n)
        if _failed(st):
            return _fail(err, st, F_SET_X, 1)
    elif clipped:
        return initialise(h, out, hidden, hidden_start, t + dt, True, err)
    return True


@numba.njit(cache=True)
def batch(h: np.ndarray, x: np.ndarray, u: np.ndarray, t: float, dt: float,
          x_low: np.ndarray, x_high: np.ndarray, hidden_start: np.ndarray,
          out: np.ndarray, err: np.ndarray) -> int:  # pragma: no cover - compiled
    """``out[i]``: one step from the state ``x[i]`` under ``u[i]``, the FMU initialised
    at ``x[i]`` and time ``t`` for each row; the rows done (all, or the failing one)."""
    nx = h[NX]
    raw, flags = np.empty(nx), np.zeros(16, dtype=np.uint8)
    hidden = np.empty(max(h[NH], 1))
    start, ui = np.empty(x.shape[1]), np.empty(u.shape[1])
    memory, k = np.zeros(1), np.empty((1, 1))    # co-simulation only
    for r in range(x.shape[0]):
        for d in range(x.shape[1]):
            start[d] = x[r, d]
        for j in range(u.shape[1]):
            ui[j] = u[r, j]
        if not initialise(h, start, hidden, hidden_start, t, False, err):
            return r
        if not step(h, ui, t, dt, x_low, x_high, raw, flags, hidden, hidden_start,
                    memory, k, out[r], err):
            return r
    return x.shape[0]


@numba.njit(cache=True)
def _taken(h: np.ndarray, start: np.ndarray, raw: np.ndarray,
           err: np.ndarray) -> bool:  # pragma: no cover - compiled
    """Whether the FMU, just initialised, shows the state ``start`` (as reset checks)."""
    if not read_state(h, raw, err):
        return False
    for i in range(h[NX]):
        if not abs(raw[i] - start[i]) <= TAKEN_TOLERANCE * (1.0 + abs(start[i])):
            return _fail(err, np.int32(0), F_NOT_TAKEN, i, raw[i])
    return True


@numba.njit(cache=True)
def _free_state(h: np.ndarray, fs: np.ndarray, state: np.ndarray) -> None:  # pragma: no cover
    """Free the FMU state held in ``state[0]`` (if any) with ``fs[2]``."""
    if state[0] != 0:
        _call2(fs[2], h[COMP], state.ctypes.data)
        state[0] = 0


@numba.njit(cache=True)
def table_cs(h: np.ndarray, fs: np.ndarray, x: np.ndarray, levels: np.ndarray, t: float,
             dt: float, x_low: np.ndarray, x_high: np.ndarray, hidden_start: np.ndarray,
             out: np.ndarray, err: np.ndarray) -> int:  # pragma: no cover - compiled
    """``out[r, l]``: one co-simulation step under ``levels[l]`` from the FMU initialised at
    the state ``x[r]`` (hidden states at ``hidden_start``) and time ``t``.

    Each row is initialised once (and checked to show its state). With the FMU
    state functions ``fs`` (get, set, free; ``fs[0] == 0``: none), the state
    after the initialisation is kept (``fmi2GetFMUstate``/``fmi3GetFMUState``)
    and restored before every further level; without them the row is
    initialised again for every level. Returns the pairs done in row-major
    order: all ``len(x) * len(levels)``, or the index of the failing pair
    (``err`` filled).
    """
    n_levels = levels.shape[0]
    raw, flags = np.empty(max(h[NX], 1)), np.zeros(16, dtype=np.uint8)
    hidden = np.empty(max(h[NH], 1))
    start, ui = np.empty(x.shape[1]), np.empty(levels.shape[1])
    memory, k = np.zeros(1), np.empty((1, 1))
    state = np.zeros(1, dtype=np.int64)
    keep = fs[0] != 0 and n_levels > 1
    for r in range(x.shape[0]):
        for d in range(x.shape[1]):
            start[d] = x[r, d]
        for lv in range(n_levels):
            done = r * n_levels + lv
            if lv == 0 or not keep:
                if not (initialise(h, start, hidden, hidden_start, t, False, err)
                        and (lv > 0 or _taken(h, start, raw, err))):
                    _free_state(h, fs, state)
                    return done
                if keep:
                    st = _call2(fs[0], h[COMP], state.ctypes.data)
                    if _failed(st):
                        _fail(err, st, F_GET_FMU_STATE, 0)
                        _free_state(h, fs, state)
                        return done
            else:
                st = _call2(fs[1], h[COMP], state[0])
                if _failed(st):
                    _fail(err, st, F_SET_FMU_STATE, 0)
                    _free_state(h, fs, state)
                    return done
            for j in range(levels.shape[1]):
                ui[j] = levels[lv, j]
            if not step(h, ui, t, dt, x_low, x_high, raw, flags, hidden, hidden_start,
                        memory, k, out[r, lv], err):
                _free_state(h, fs, state)
                return done
    _free_state(h, fs, state)
    return x.shape[0] * n_levels


@numba.njit(cache=True)
def levels_me(h: np.ndarray, start: np.ndarray, levels: np.ndarray, t: float, dt: float,
              x_low: np.ndarray, x_high: np.ndarray, memory: np.ndarray, k: np.ndarray,
              out: np.ndarray, err: np.ndarray) -> int:  # pragma: no cover - compiled
    """``out[l]``: one model-exchange period under ``levels[l]`` from the FMU as it is now
    (just initialised at the state ``start`` and time ``t``), for every level.

    The continuous-state vector read first is written back, with the time, before
    every level, and the integrator's step size starts afresh (``memory[0] = 0``),
    as after a reset: for an FMU without events (the only kind
    :func:`integrate` steps) time, continuous states and inputs are all its
    state. Returns the levels done (all, or the failing one; ``err`` filled).
    """
    c, n = h[COMP], np.int64(h[ME_NX])
    raw, flags = np.empty(max(h[NX], 1)), np.zeros(16, dtype=np.uint8)
    hidden, hidden_start = np.empty(1), np.empty(1)     # unused: no re-initialisation
    saved, ui = np.empty(max(n, 1)), np.empty(levels.shape[1])
    if not _taken(h, start, raw, err):
        return 0
    st = _call3(h[ME_GET_X], c, saved.ctypes.data, n)
    if _failed(st):
        _fail(err, st, F_GET_X, 0)
        return 0
    for lv in range(levels.shape[0]):
        if lv > 0:
            st = _call2(h[ME_SET_TIME], c, t)
            if _failed(st):
                _fail(err, st, F_INTEGRATOR, 0)
                return lv
            st = _call3(h[ME_SET_X], c, saved.ctypes.data, n)
            if _failed(st):
                _fail(err, st, F_SET_X, 0)
                return lv
        memory[0] = 0.0
        for j in range(levels.shape[1]):
            ui[j] = levels[lv, j]
        if not step(h, ui, t, dt, x_low, x_high, raw, flags, hidden, hidden_start, memory,
                    k, out[lv], err):
            return lv
    return levels.shape[0]
