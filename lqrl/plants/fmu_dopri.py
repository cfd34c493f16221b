"""Dormand-Prince 5(4) over a model-exchange FMU without events, in compiled code.

:func:`integrate` integrates the FMU's equations over one sampling period
through the function pointers of the handle (:mod:`lqrl.plants.fmu_abi`):
``fmi2SetTime``, ``fmi2SetContinuousStates`` and ``fmi2GetDerivatives`` for
every stage, ``fmi2CompletedIntegratorStep`` after each accepted step where
the FMU needs it.
"""

from __future__ import annotations

import lqrl._numba_cache  # noqa: F401  (first: points numba's cache, see there)

# isort: split
import numba
import numpy as np

from lqrl.plants.fmu_abi import (
    COMP,
    F_DERIVATIVES,
    F_EVENT,
    F_GET_X,
    F_INTEGRATOR,
    F_SET_X,
    M_STEP,
    ME_COMPLETED,
    ME_GET_DX,
    ME_GET_X,
    ME_NX,
    ME_SET_TIME,
    ME_SET_X,
    ONE32,
    call2,
    call3,
    call4,
    failed,
    record,
)

__all__ = ["MAX_STEPS", "integrate"]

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



@numba.njit(cache=True)
def _derivatives(h: np.ndarray, t: float, x: np.ndarray, dx: np.ndarray,
                 err: np.ndarray) -> bool:  # pragma: no cover - compiled
    """``dx = f(t, x)`` of a model-exchange FMU (time, states, derivatives)."""
    c, nx = h[COMP], np.int64(h[ME_NX])
    st = call2(h[ME_SET_TIME], c, t)
    if failed(st):
        return record(err, st, F_INTEGRATOR, 0)
    st = call3(h[ME_SET_X], c, x.ctypes.data, nx)
    if failed(st):
        return record(err, st, F_SET_X, 0)
    st = call3(h[ME_GET_DX], c, dx.ctypes.data, nx)
    if failed(st):
        return record(err, st, F_DERIVATIVES, 0)
    return True


@numba.njit(cache=True)
def integrate(h: np.ndarray, t0: float, dt: float, rtol: float, atol: np.ndarray,
              memory: np.ndarray, k: np.ndarray, err: np.ndarray) -> bool:  # pragma: no cover
    """Integrate a model-exchange FMU without events from ``t0`` to ``t0 + dt``.

    Dormand-Prince 5(4) with error control (``|e_i| <= atol_i + rtol
    max(|x_i|, |x_i'|)`` in the RMS norm), the usual step-size controller
    (safety 0.9, factors within [0.2, 5]) and first-same-as-last stages; the
    step size proposed at the end of a period starts the next one
    (``memory[M_STEP]``, 0: start with ``dt / 10``). ``k`` (9, nx) is scratch: the
    seven stages, the state and the trial state. Calls
    ``fmi2CompletedIntegratorStep`` after each accepted step where the FMU
    needs it (an event it asks for is a failure: events need CVode). Leaves
    the FMU at ``t0 + dt`` with the final state set.
    """
    c, nx = h[COMP], h[ME_NX]
    x, y = k[7], k[8]
    st = call3(h[ME_GET_X], c, x.ctypes.data, np.int64(nx))
    if failed(st):
        return record(err, st, F_GET_X, 0)
    end = t0 + dt
    hs = memory[M_STEP] if memory[M_STEP] > 0.0 else dt / 10.0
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
            return record(err, np.int32(-1), F_INTEGRATOR, 0)
        factor = 5.0 if norm == 0.0 else min(5.0, max(0.2, 0.9 * norm ** -0.2))
        if norm <= 1.0:
            t = t_new
            for i in range(nx):
                x[i] = y[i]
                k[0, i] = k[6, i]
            if h[ME_COMPLETED] != 0:
                st = call4(h[ME_COMPLETED], c, ONE32, flags.ctypes.data,
                            flags.ctypes.data + 4)
                if failed(st):
                    return record(err, st, F_EVENT, 0)
                if flags[0] != 0 or flags[4] != 0:
                    return record(err, np.int32(-1), F_EVENT, 1)
            if not last or step_h >= hs:
                hs = step_h * factor
            if last:
                break
        else:
            hs = step_h * factor
        if hs < 1e-14 * dt:
            return record(err, np.int32(-1), F_INTEGRATOR, 1)
    else:
        return record(err, np.int32(-1), F_INTEGRATOR, 2)
    memory[M_STEP] = hs
    st = call2(h[ME_SET_TIME], c, end)
    if failed(st):
        return record(err, st, F_INTEGRATOR, 0)
    st = call3(h[ME_SET_X], c, x.ctypes.data, np.int64(nx))
    if failed(st):
        return record(err, st, F_SET_X, 0)
    return True
