"""An FMU's step in compiled code: its C functions called from numba.

:class:`~lqrl.plants.fmu.FMUPlant` makes each step through fmpy's Python
wrappers. For an FMU whose variables map one to one onto the plant's vectors
(no ``observe``/``actuate``), the same calls — ``fmi2SetReal``,
``fmi2DoStep`` (co-simulation) or the integrator over the model equations
(model exchange: CVode, :mod:`lqrl.plants.fmu_cvode`, or Dormand-Prince,
:mod:`lqrl.plants.fmu_dopri`), ``fmi2GetReal``, and the re-initialisation at
a clipped state (``fmi2Reset``, the parameters, the start values,
``fmi2SetupExperiment``, ``fmi2EnterInitializationMode``,
``fmi2ExitInitializationMode``; the FMI 3.0 ones likewise) — can be made from
compiled code through the function pointers of the library fmpy loaded.
:func:`step` is that step, in the order the Python plant makes its calls, so
the two give the same numbers; the compiled learning loop
(:func:`lqrl.learning.kernels.run_segment_fmu`), the compiled scorer, the
plant's batch step and its transition tables call it.

The plant describes its FMU with the handle of :mod:`lqrl.plants.fmu_abi`.
"""

from __future__ import annotations

import lqrl._numba_cache  # noqa: F401  (first: points numba's cache, see there)

# isort: split
import numba
import numpy as np

from lqrl.plants.fmu_abi import (
    COMP,
    CVODE,
    DO_STEP,
    ENTER,
    EXIT,
    F_CT_MODE,
    F_DO_STEP,
    F_ENTER,
    F_EXIT,
    F_GET_FMU_STATE,
    F_GET_HIDDEN,
    F_GET_STATE,
    F_GET_X,
    F_INTEGRATOR,
    F_NONFINITE,
    F_NOT_TAKEN,
    F_RESET,
    F_SET_FMU_STATE,
    F_SET_INPUT,
    F_SET_PARAM,
    F_SET_START,
    F_SET_X,
    F_SETUP,
    F_TERMINATE,
    FMI2,
    FMI3,
    GET_REAL,
    H_VR,
    HIDDEN_PARAMS,
    HS_VR,
    I_NOMINALS,
    I_TIME_EVENT,
    KIND,
    M_ATOL,
    M_EVENT_DEFINED,
    M_EVENTS,
    M_RESTART,
    M_STEP,
    M_TOL,
    ME2,
    ME_ENTER_CT,
    ME_GET_X,
    ME_INDEX,
    ME_INTEGRATOR,
    ME_NOMINALS,
    ME_NX,
    ME_SET_TIME,
    ME_SET_X,
    NH,
    NPARAM,
    NU,
    NX,
    ONE32,
    PARAMS,
    RESET,
    SET_REAL,
    SETUP,
    TAKEN_TOLERANCE,
    U_LAST,
    U_VR,
    X_VR,
    XS_VR,
    ZERO32,
    N,
    call1,
    call2,
    call3,
    call4,
    call6,
    call8,
    doubles,
    failed,
    record,
    values,
)
from lqrl.plants.fmu_cvode import advance, event_iteration
from lqrl.plants.fmu_dopri import integrate

__all__ = ["F_REINITIALISE", "after_period", "batch", "enter_continuous_time", "fail",
           "initialise", "initialise_me", "levels_me", "read_state", "restart_integrator",
           "step", "table_cs"]

#: ``err[1]`` of :func:`levels_me` when an event changed the FMU during a level: the
#: further levels need the row initialised again (not a failure).
F_REINITIALISE = 99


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
            st = values(h, h[GET_REAL], h[H_VR], nh, hidden.ctypes.data)
            if failed(st):
                return record(err, st, F_GET_HIDDEN, 0)
        else:
            for i in range(nh):
                hidden[i] = hidden_start[i]
    st = call1(h[RESET], h[COMP])
    if failed(st):
        return record(err, st, F_RESET, 0)
    for p in range(h[NPARAM]):
        q = PARAMS + 4 * p
        st = values(h, h[q], h[q + 1], h[q + 2], h[q + 3])
        if failed(st):
            return record(err, st, F_SET_PARAM, p)
    st = values(h, h[SET_REAL], h[XS_VR], h[N], start.ctypes.data)
    if failed(st):
        return record(err, st, F_SET_START, 0)
    if nh > 0 and (carry or h[HIDDEN_PARAMS] == 0):
        st = values(h, h[SET_REAL], h[HS_VR], nh, hidden.ctypes.data)
        if failed(st):
            return record(err, st, F_SET_START, 0)
    if h[KIND] != FMI3:
        st = call6(h[SETUP], h[COMP], ZERO32, 0.0, t, ZERO32, 0.0)
        if failed(st):
            return record(err, st, F_SETUP, 0)
    st = call6(h[ENTER], h[COMP], ZERO32, 0.0, t, ZERO32, 0.0) if h[KIND] == FMI3 else (
        call1(h[ENTER], h[COMP]))
    if failed(st):
        return record(err, st, F_ENTER, 0)
    st = call1(h[EXIT], h[COMP])
    if failed(st):
        return record(err, st, F_EXIT, 0)
    return True


@numba.njit(cache=True)
def read_state(h: np.ndarray, raw: np.ndarray, err: np.ndarray) -> bool:  # pragma: no cover
    """The state variables' values into ``raw`` (``fmi2GetReal``/``fmi3GetFloat64``)."""
    st = values(h, h[GET_REAL], h[X_VR], h[NX], raw.ctypes.data)
    if failed(st):
        return record(err, st, F_GET_STATE, 0)
    return True


@numba.njit(cache=True)
def fail(err: np.ndarray, code: int, index: int, value: float) -> bool:  # pragma: no cover
    """Record a failure the caller found (status 0) in ``err``; False."""
    return record(err, np.int32(0), code, index, value)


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
    last successful time. Model exchange (kind ``ME2``): the driver's integrator
    over the period (``memory``: the driver's memory, slots ``M_*``; ``k`` (9, nx)
    scratch), CVode restarted where the input values changed (they are kept in
    the plant's last-input buffer), and a clipped state written into the
    continuous-state vector. False with ``err`` filled if a call failed, the
    FMU asked to terminate or a state is not finite (``err[2]``: its index).
    """
    last = doubles(h[U_LAST], h[NU])
    changed = False
    for j in range(h[NU]):
        if last[j] != u[j]:
            last[j], changed = u[j], True
    st = values(h, h[SET_REAL], h[U_VR], h[NU], u.ctypes.data)
    if failed(st):
        return record(err, st, F_SET_INPUT, 0)
    if h[KIND] == ME2:
        if h[ME_INTEGRATOR] == CVODE:
            if changed:
                memory[M_RESTART] = 1.0      # the held input jumps: restart CVode
            if not advance(h, t, dt, memory, err):
                return False
        elif not integrate(h, t, dt, memory[M_TOL], memory[M_ATOL:], memory, k, err):
            return False
        st = np.int32(0)
    elif h[KIND] == FMI2:
        st = call4(h[DO_STEP], h[COMP], t, dt, ONE32)
    else:
        base = flags.ctypes.data
        st = call8(h[DO_STEP], h[COMP], t, dt, ONE32, base, base + 1, base + 2, base + 8)
    if failed(st):
        return record(err, st, F_DO_STEP, 0)
    if h[KIND] == FMI3 and flags[1] != 0:
        return record(err, np.int32(-1), F_TERMINATE, 0)
    nx = h[NX]
    st = values(h, h[GET_REAL], h[X_VR], nx, raw.ctypes.data)
    if failed(st):
        return record(err, st, F_GET_STATE, 0)
    clipped = False
    for i in range(nx):
        v = raw[i]
        if not (x_low[i] <= v <= x_high[i]):
            if not np.isfinite(v):
                return record(err, np.int32(0), F_NONFINITE, i, v)
            v = x_low[i] if v < x_low[i] else x_high[i]
            clipped = True
        out[i] = v
    if clipped and h[KIND] == ME2:
        x = k[7]
        c, n = h[COMP], np.int64(h[ME_NX])
        st = call3(h[ME_GET_X], c, x.ctypes.data, n)
        if failed(st):
            return record(err, st, F_GET_X, 1)        # index 1: after the period
        for i in range(nx):
            x[h[h[ME_INDEX] + i]] = out[i]
        st = call3(h[ME_SET_X], c, x.ctypes.data, n)
        if failed(st):
            return record(err, st, F_SET_X, 1)
        memory[M_RESTART] = 1.0              # a state set from outside: restart CVode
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
            return record(err, np.int32(0), F_NOT_TAKEN, i, raw[i])
    return True


@numba.njit(cache=True)
def _free_state(h: np.ndarray, fs: np.ndarray, state: np.ndarray) -> None:  # pragma: no cover
    """Free the FMU state held in ``state[0]`` (if any) with ``fs[2]``."""
    if state[0] != 0:
        call2(fs[2], h[COMP], state.ctypes.data)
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
                    st = call2(fs[0], h[COMP], state.ctypes.data)
                    if failed(st):
                        record(err, st, F_GET_FMU_STATE, 0)
                        _free_state(h, fs, state)
                        return done
            else:
                st = call2(fs[1], h[COMP], state[0])
                if failed(st):
                    record(err, st, F_SET_FMU_STATE, 0)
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
    every level, and the integrator starts afresh (CVode restarted,
    Dormand-Prince's step size forgotten), as after a reset: while no event
    happens, time, continuous states and inputs are all the FMU's state. Where
    an event happened during a level, the further levels need the row
    initialised again: the levels done so far are returned with ``err[1] ==
    F_REINITIALISE``. Returns the levels done (all, or the failing one, ``err``
    filled).
    """
    c, n = h[COMP], np.int64(h[ME_NX])
    raw, flags = np.empty(max(h[NX], 1)), np.zeros(16, dtype=np.uint8)
    hidden, hidden_start = np.empty(1), np.empty(1)     # unused: no re-initialisation
    saved, ui = np.empty(max(n, 1)), np.empty(levels.shape[1])
    if not _taken(h, start, raw, err):
        return 0
    st = call3(h[ME_GET_X], c, saved.ctypes.data, n)
    if failed(st):
        record(err, st, F_GET_X, 0)
        return 0
    for lv in range(levels.shape[0]):
        if lv > 0:
            st = call2(h[ME_SET_TIME], c, t)
            if failed(st):
                record(err, st, F_INTEGRATOR, 0)
                return lv
            st = call3(h[ME_SET_X], c, saved.ctypes.data, n)
            if failed(st):
                record(err, st, F_SET_X, 0)
                return lv
        restart_integrator(memory)
        for j in range(levels.shape[1]):
            ui[j] = levels[lv, j]
        events = memory[M_EVENTS]
        if not step(h, ui, t, dt, x_low, x_high, raw, flags, hidden, hidden_start, memory,
                    k, out[lv], err):
            return lv
        if memory[M_EVENTS] != events and lv + 1 < levels.shape[0]:
            fail(err, F_REINITIALISE, 0, 0.0)
            return lv + 1
    return levels.shape[0]


@numba.njit(cache=True)
def restart_integrator(memory: np.ndarray) -> None:  # pragma: no cover - compiled
    """The integrator starts afresh at the next period: CVode restarts,
    Dormand-Prince forgets its step size."""
    memory[M_RESTART], memory[M_STEP] = 1.0, 0.0


@numba.njit(cache=True)
def enter_continuous_time(h: np.ndarray, memory: np.ndarray,
                          err: np.ndarray) -> bool:  # pragma: no cover - compiled
    """What follows the initialisation of a model-exchange FMU: the event iteration,
    continuous-time mode and the integrator reset (Dormand-Prince also takes the
    nominal values of the states times the tolerance as absolute tolerances, and
    fails on a time event, which it cannot integrate). False with ``err`` filled on
    a failure."""
    if not event_iteration(h, memory, err):
        return False
    st = call1(h[ME_ENTER_CT], h[COMP])
    if failed(st):
        return record(err, st, F_CT_MODE, 0)
    restart_integrator(memory)
    if h[ME_INTEGRATOR] != CVODE:
        if memory[M_EVENT_DEFINED] != 0.0:
            return record(err, np.int32(-1), F_INTEGRATOR, I_TIME_EVENT)
        nx = np.int64(h[ME_NX])
        atol = memory[M_ATOL:]
        st = call3(h[ME_NOMINALS], h[COMP], atol.ctypes.data, nx)
        if failed(st):
            return record(err, st, F_INTEGRATOR, I_NOMINALS)
        for i in range(nx):
            atol[i] *= memory[M_TOL]
    return True


@numba.njit(cache=True)
def initialise_me(h: np.ndarray, start: np.ndarray, hidden: np.ndarray,
                  hidden_start: np.ndarray, t: float, memory: np.ndarray,
                  err: np.ndarray) -> bool:  # pragma: no cover - compiled
    """:func:`initialise` for a model-exchange FMU, then :func:`enter_continuous_time`,
    as the driver does."""
    return (initialise(h, start, hidden, hidden_start, t, False, err)
            and enter_continuous_time(h, memory, err))
