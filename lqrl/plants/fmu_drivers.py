"""One loaded FMU instance per interface: FMI 2.0 CS, FMI 2.0 ME, FMI 3.0 CS.

A driver owns the extracted folder, the loaded library and the instance, and
offers what :class:`~lqrl.plants.fmu.FMUPlant` needs, the same way for every
interface:

- :meth:`initialise` — reset the instance, let the plant set parameters and
  start values, initialise at a given time (model exchange: also the event
  iteration and continuous-time mode);
- ``set_real`` / ``get_real`` — ``(value references, count, ctypes buffer)``
  calls bound once;
- :meth:`advance` — one sampling period with the inputs held: ``fmi2DoStep``,
  ``fmi3DoStep``, or CVode (fmpy's :class:`~fmpy.sundials.CVodeSolver`) over
  the model equations, re-initialised at the start of a period where the held
  input jumps or the state was set, with step, time and state events handled
  as :func:`fmpy.simulate_fmu` handles them;
- :meth:`close` — free the instance, unload the library, delete the folder
  (once; also by the garbage collector through the plant's finalizer).

FMI calls that fail raise :class:`fmpy.fmi1.FMICallException`; a failure of
the integrator raises :class:`SolverFailure`.
"""

from __future__ import annotations

import ctypes
import functools
import math
import shutil
import tempfile
from collections import deque
from collections.abc import Callable
from ctypes import (
    Array,
    byref,
    c_bool,
    c_double,
    c_float,
    c_int,
    c_int8,
    c_int16,
    c_int32,
    c_int64,
    c_uint8,
    c_uint16,
    c_uint32,
    c_uint64,
)
from pathlib import Path
from typing import Any

import fmpy
import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2False,
    fmi2True,
)

from lqrl.errors import PlantError
from lqrl.plants.fmu_model import FMUModel

__all__ = ["Driver", "SolverFailure", "open_driver"]

STATUS2 = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")
STATUS3 = ("fmi3OK", "fmi3Warning", "fmi3Discard", "fmi3Error", "fmi3Fatal")
FATAL = 4
_WARNING = 1

Setter = Callable[[Array[Any], int, Array[Any]], Any]


class SolverFailure(Exception):
    """The integrator of a model-exchange FMU failed (message from CVode or the FMU)."""


class Driver:
    """What every interface shares: the folder, the log, freeing the instance."""

    #: The integrator named in a failure of :meth:`advance`.
    integrator_name = "DoStep"

    #: ``"fmi2"`` or ``"fmi3"``: the prefix of the FMI function names.
    prefix = "fmi2"

    def __init__(self, model: FMUModel, instance_name: str, tolerance: float) -> None:
        self.model = model
        self.log: deque[str] = deque(maxlen=20)
        #: The log message of a failure the importer saw late (after further calls).
        self.failure_message: str | None = None
        self.fatal = False
        self.fmu: Any = None
        self.tolerance = tolerance
        self.directory = Path(tempfile.mkdtemp(prefix="lqrl-fmu-"))
        folder = fmpy.platform if model.version == "2.0" else fmpy.platform_tuple
        try:
            fmpy.extract(model.path, self.directory,
                         include=lambda n: n == "modelDescription.xml" or n.startswith(
                             (f"binaries/{folder}/", "resources/")))
            self._load(instance_name)
        except Exception as exc:
            self.close()
            detail = f"; FMU log: {self.log[-1]}" if self.log else ""
            raise PlantError(f"FMU {model.identifier!r} from {str(model.path)!r} could not be "
                             f"loaded and instantiated: {exc}{detail}") from exc

    def status_label(self, status: int) -> str:
        """The FMI name of a status code."""
        names = STATUS2 if self.prefix == "fmi2" else STATUS3
        return names[status] if 0 <= status < len(names) else "illegal status"

    # -- to be provided per interface --------------------------------------------------
    def _load(self, instance_name: str) -> None:
        raise NotImplementedError

    def setter(self, var_type: str) -> tuple[Setter, type]:
        """The bound setter of a variable type and the ctype of its values."""
        raise NotImplementedError

    def initialise(self, before: Callable[[], None], t: float) -> None:
        """Reset the instance, call ``before`` (parameters, start values), initialise at ``t``."""
        raise NotImplementedError

    #: The FMI functions compiled code calls (:mod:`lqrl.plants.fmu_compiled`), without
    #: the prefix, in the handle's slot order; empty where it cannot step this interface.
    compiled_functions: tuple[str, ...] = ()

    def address(self, function: str) -> int:
        """The address of the library's ``prefix + function`` (``setter_name`` names them)."""
        return int(ctypes.cast(getattr(self.fmu.dll, self.prefix + function),
                               ctypes.c_void_p).value or 0)

    def setter_name(self, var_type: str) -> str:
        """The FMI setter of a variable type, without the prefix (``SetReal``, ...)."""
        raise NotImplementedError

    def advance(self, t: float, dt: float) -> None:
        """Simulate from ``t`` to ``t + dt`` with the inputs held."""
        raise NotImplementedError

    def close(self) -> None:
        """Free the instance, unload the library, delete the folder (idempotent)."""
        fmu, self.fmu = self.fmu, None
        if fmu is not None:
            try:
                if not self.fatal:
                    self._free_instance(fmu)
            finally:
                fmu.freeLibrary()
        shutil.rmtree(self.directory, ignore_errors=True)

    def _free_instance(self, fmu: Any) -> None:
        raise NotImplementedError


class _FMI2(Driver):
    """FMI 2.0: callbacks, value setters; the CS and ME drivers derive from it."""

    def _callbacks(self) -> fmi2CallbackFunctions:
        log = self.log

        def logger(env: Any, name: Any, status: int, category: Any, message: Any) -> None:
            text = message.decode("utf-8", "replace") if message else ""
            log.append(f"[{self.status_label(status)}] {text}")

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        return callbacks

    def _instantiate(self, cls: type, instance_name: str) -> None:
        fmu = cls(guid=self.model.md.guid, modelIdentifier=self.model.identifier,
                  unzipDirectory=str(self.directory), instanceName=instance_name)
        self.callbacks = self._callbacks()
        try:
            fmu.instantiate(callbacks=self.callbacks, loggingOn=False)
        except Exception:
            fmu.freeLibrary()
            raise
        self.fmu, self.c = fmu, fmu.component
        self.set_real = functools.partial(fmu.fmi2SetReal, fmu.component)
        self.get_real = functools.partial(fmu.fmi2GetReal, fmu.component)

    def setter_name(self, var_type: str) -> str:
        return {"Real": "SetReal", "Boolean": "SetBoolean"}.get(var_type, "SetInteger")

    def setter(self, var_type: str) -> tuple[Setter, type]:
        fmu, c = self.fmu, self.c
        if var_type == "Real":
            function, ctype = fmu.fmi2SetReal, c_double
        elif var_type == "Boolean":
            function, ctype = fmu.fmi2SetBoolean, c_int
        else:
            function, ctype = fmu.fmi2SetInteger, c_int
        return (lambda vrs, n, values: function(c, vrs, n, values)), ctype

    def _setup(self, before: Callable[[], None], t: float) -> None:
        fmu, c = self.fmu, self.c
        fmu.fmi2Reset(c)
        before()
        fmu.fmi2SetupExperiment(c, fmi2False, 0.0, t, fmi2False, 0.0)
        fmu.fmi2EnterInitializationMode(c)
        fmu.fmi2ExitInitializationMode(c)

    def _free_instance(self, fmu: Any) -> None:
        fmu.fmi2FreeInstance(fmu.component)


class CS2Driver(_FMI2):
    """FMI 2.0 co-simulation: one ``fmi2DoStep`` per sampling period."""

    compiled_functions = ("SetReal", "GetReal", "DoStep", "Reset", "SetupExperiment",
                          "EnterInitializationMode", "ExitInitializationMode")

    def _load(self, instance_name: str) -> None:
        self._instantiate(FMU2Slave, instance_name)
        self._do_step = self.fmu.fmi2DoStep

    def initialise(self, before: Callable[[], None], t: float) -> None:
        self._setup(before, t)

    def advance(self, t: float, dt: float) -> None:
        self._do_step(self.c, t, dt, fmi2True)


class _HeldInput:
    """fmpy's solver asks its input object to apply itself; the plant already has."""

    def apply(self, time: float, *args: Any, **kwargs: Any) -> None:
        """Nothing to do: the input is held over the sampling period."""


@functools.cache
def _solver_class() -> type:
    """fmpy's CVode wrapper with a leaner right-hand side that passes on failures.

    fmpy's own calls three FMU functions through Python wrappers and finds each
    vector's data with two ctypes casts per call; this one caches the data
    pointer of each of CVode's vectors (they keep their memory for the solver's
    life) and lets the driver's ``rhs`` return the status for CVode (negative:
    stop the integration).
    """
    from fmpy.sundials import CVodeSolver
    from fmpy.sundials.nvector_serial import N_VectorContent_Serial

    class Solver(CVodeSolver):  # type: ignore[misc]
        rhs: Callable[[float, Any, Any, int], int]

        def f(self, t: float, y: Any, ydot: Any, user_data: Any) -> int:
            data = self.__dict__.setdefault("_data", {})
            ky, kd = y.contents.content, ydot.contents.content
            py = data.get(ky)
            if py is None:
                py = data[ky] = ctypes.cast(ky, N_VectorContent_Serial).contents.data
            pd = data.get(kd)
            if pd is None:
                pd = data[kd] = ctypes.cast(kd, N_VectorContent_Serial).contents.data
            return self.rhs(t, py, pd, self.nx)

    return Solver


class ME2Driver(_FMI2):
    """FMI 2.0 model exchange integrated by CVode (BDF) over each sampling period."""

    integrator_name = "CVode"

    def _load(self, instance_name: str) -> None:
        self._instantiate(FMU2Model, instance_name)
        md = self.model.md
        self.nx, self.nz = md.numberOfContinuousStates, md.numberOfEventIndicators
        self.needs_step = bool(md.modelExchange.needsCompletedIntegratorStep)
        self.solver: Any = None
        self.callback_error: Exception | None = None
        self.next_event: float | None = None
        self.continuous = (c_double * max(self.nx, 1))()
        #: Whether the integrator must restart at the next step: set after an
        #: initialisation, a state set from outside, and by the plant when the
        #: held input changes (a jump in the right-hand side). While the input
        #: stays, CVode goes on with its step size and order.
        self.restart = True

    def _rhs(self, t: float, x: Any, dx: Any, nx: int) -> int:
        """The right-hand side for CVode: time, states, derivatives. A failing
        derivative call is kept, reported after the step, and stops the
        integration (a negative return value)."""
        c = self.c
        self._raw_set_time(c, t)
        self._raw_set_x(c, x, nx)
        status = self._raw_get_dx(c, dx, nx)
        if status > _WARNING:
            self.callback_error = FMICallException(function="fmi2GetDerivatives",
                                                   status=status)
            self.failure_message = self.log[-1] if self.log else None
            return -1
        return 0

    def _event_iteration(self) -> None:
        fmu = self.fmu
        needed, self.next_event = True, None
        while needed:
            needed, terminate, _, _, defined, when = fmu.newDiscreteStates()
            if terminate:
                raise SolverFailure("the FMU requested termination (fmi2NewDiscreteStates)")
            self.next_event = when if defined else None

    def initialise(self, before: Callable[[], None], t: float) -> None:
        self._setup(before, t)
        self._event_iteration()
        self.fmu.fmi2EnterContinuousTimeMode(self.c)
        self.restart = True
        if self.solver is None:
            # the integrator calls these for every right-hand side: the library's
            # functions themselves (fmpy set their argument types), without fmpy's
            # per-call wrapper; the derivative call's status is checked in _rhs
            fmu, dll, c = self.fmu, self.fmu.dll, self.c
            self._raw_get_dx = dll.fmi2GetDerivatives
            self._raw_set_x, self._raw_set_time = dll.fmi2SetContinuousStates, dll.fmi2SetTime
            solver = _solver_class()(
                nx=self.nx, nz=self.nz, get_x=fmu.getContinuousStates,
                set_x=functools.partial(dll.fmi2SetContinuousStates, c),
                get_dx=fmu.getDerivatives, get_z=fmu.getEventIndicators,
                get_nominals=fmu.getNominalsOfContinuousStates,
                set_time=functools.partial(dll.fmi2SetTime, c), input=_HeldInput(),
                startTime=t, relativeTolerance=self.tolerance, maxNumSteps=100_000)
            solver.rhs = self._rhs
            self.solver = solver

    def get_states(self) -> Array[c_double]:
        """The continuous-state vector (a buffer owned by the driver)."""
        self.fmu.fmi2GetContinuousStates(self.c, self.continuous, self.nx)
        return self.continuous

    def set_states(self) -> None:
        """Write :meth:`get_states`'s buffer back into the FMU."""
        self.fmu.fmi2SetContinuousStates(self.c, self.continuous, self.nx)
        self.restart = True

    def advance(self, t: float, dt: float) -> None:
        fmu, solver, end = self.fmu, self.solver, t + dt
        self.callback_error = self.failure_message = None
        time = t
        if self.restart:
            solver.reset(time)
            self.restart = False
        while True:
            target = end
            if self.next_event is not None and time < self.next_event < end:
                target = self.next_event
            try:
                state_event, _, time = solver.step(time, target)
            except RuntimeError as exc:
                if self.callback_error is not None:
                    raise self.callback_error from None
                raise SolverFailure(str(exc)) from None
            if self.callback_error is not None:
                raise self.callback_error
            fmu.fmi2SetTime(self.c, time)
            step_event = False
            if self.needs_step:
                step_event, terminate = fmu.completedIntegratorStep()
                if terminate:
                    raise SolverFailure("the FMU requested termination "
                                        "(fmi2CompletedIntegratorStep)")
            time_event = self.next_event is not None and math.isclose(time, self.next_event)
            if state_event or step_event or time_event:
                fmu.fmi2EnterEventMode(self.c)
                self._event_iteration()
                fmu.fmi2EnterContinuousTimeMode(self.c)
                solver.reset(time)
                self.restart = False
            if time >= end or math.isclose(time, end, rel_tol=1e-12, abs_tol=1e-14):
                break
        if time != end:
            fmu.fmi2SetTime(self.c, end)

    def close(self) -> None:
        self.solver = None  # frees the CVode memory before the library goes
        super().close()


#: What a failure code of :func:`lqrl.plants.fmu_compiled.integrate` says.
_INTEGRATOR_FAILURES = {0: "the step-size controller met a non-finite error estimate",
                        1: "the step size fell below 1e-14 of the sampling period",
                        2: "more than 100,000 steps in one sampling period"}


class DopriME2Driver(ME2Driver):
    """FMI 2.0 model exchange without events, integrated in compiled code.

    Dormand-Prince 5(4) (:func:`lqrl.plants.fmu_compiled.integrate`) over each
    sampling period, with the relative tolerance and CVode's absolute
    tolerances (the nominal values of the states times it); its step size is
    carried from period to period and starts afresh at each initialisation.
    For FMUs without event indicators and without time events (an FMU that
    defines a time event at initialisation is refused then).
    """

    integrator_name = "Dormand-Prince"
    compiled_functions = ("SetReal", "GetReal", "", "Reset", "SetupExperiment",
                          "EnterInitializationMode", "ExitInitializationMode")

    def _load(self, instance_name: str) -> None:
        super()._load(instance_name)
        from lqrl.plants import fmu_compiled as fc

        nx = max(self.nx, 1)
        self.memory = np.zeros(2 + nx)
        self.memory[1] = self.tolerance
        self.scratch = np.zeros((9, nx))
        self.err = np.zeros(4)
        h = np.zeros(fc.PARAMS, dtype=np.int64)
        h[fc.KIND], h[fc.COMP] = fc.ME2, int(self.c.value if hasattr(self.c, "value")
                                              else self.c)
        h[fc.ME_SET_TIME], h[fc.ME_SET_X] = self.address("SetTime"), self.address(
            "SetContinuousStates")
        h[fc.ME_GET_X], h[fc.ME_GET_DX] = self.address("GetContinuousStates"), self.address(
            "GetDerivatives")
        h[fc.ME_NX] = self.nx
        h[fc.ME_COMPLETED] = self.address("CompletedIntegratorStep") if self.needs_step else 0
        self.handle = h

    def initialise(self, before: Callable[[], None], t: float) -> None:
        self._setup(before, t)
        self._event_iteration()
        self.fmu.fmi2EnterContinuousTimeMode(self.c)
        if self.next_event is not None:
            raise SolverFailure(f"the FMU defines a time event at t = {self.next_event:g}; "
                                "integrator='dopri5' integrates FMUs without events, use "
                                "integrator='cvode'")
        nominal = (c_double * max(self.nx, 1))()
        self.fmu.fmi2GetNominalsOfContinuousStates(self.c, nominal, self.nx)
        self.memory[0] = 0.0
        self.memory[2:2 + self.nx] = np.array(nominal[:self.nx]) * self.tolerance

    def advance(self, t: float, dt: float) -> None:
        from lqrl.plants import fmu_compiled as fc

        if not fc.integrate(self.handle, t, dt, self.memory[1], self.memory[2:], self.memory,
                            self.scratch, self.err):
            raise self.failure(self.err)

    def failure(self, err: np.ndarray) -> Exception:
        """The exception of a failure :func:`~lqrl.plants.fmu_compiled.integrate` recorded."""
        from lqrl.plants import fmu_compiled as fc

        status, code, index = (int(v) for v in err[:3])
        if code == fc.F_INTEGRATOR and status < 0:
            return SolverFailure(_INTEGRATOR_FAILURES.get(index, "failed"))
        if code == fc.F_EVENT and status < 0:
            return SolverFailure("the FMU asked for an event (fmi2CompletedIntegratorStep); "
                                 "integrator='dopri5' integrates FMUs without events, use "
                                 "integrator='cvode'")
        self.failure_message = self.log[-1] if self.log else None
        name = {fc.F_INTEGRATOR: "SetTime"}.get(code, fc.FUNCTIONS[code])
        return FMICallException(function=self.prefix + name, status=status)


_FMI3_CTYPES = {"Float64": c_double, "Float32": c_float, "Int8": c_int8, "UInt8": c_uint8,
                "Int16": c_int16, "UInt16": c_uint16, "Int32": c_int32, "UInt32": c_uint32,
                "Int64": c_int64, "UInt64": c_uint64, "Boolean": c_bool, "Enumeration": c_int64}


class CS3Driver(Driver):
    """FMI 3.0 co-simulation (fmpy's ``FMU3Slave``): one ``fmi3DoStep`` per period."""

    prefix = "fmi3"
    compiled_functions = ("SetFloat64", "GetFloat64", "DoStep", "Reset", "",
                          "EnterInitializationMode", "ExitInitializationMode")

    def setter_name(self, var_type: str) -> str:
        return "SetInt64" if var_type == "Enumeration" else f"Set{var_type}"

    def _load(self, instance_name: str) -> None:
        from fmpy.fmi3 import FMU3Slave

        log = self.log

        def logger(env: Any, status: int, category: Any, message: Any) -> None:
            text = message.decode("utf-8", "replace") if message else ""
            log.append(f"[{self.status_label(status)}] {text}")

        fmu = FMU3Slave(guid=self.model.md.guid, modelIdentifier=self.model.identifier,
                        unzipDirectory=str(self.directory), instanceName=instance_name)
        try:
            fmu.instantiate(visible=False, loggingOn=False, logMessage=logger)
        except Exception:
            fmu.freeLibrary()
            raise
        self.fmu, self.c = fmu, fmu.component
        c, get64, set64 = fmu.component, fmu.fmi3GetFloat64, fmu.fmi3SetFloat64
        self.get_real = lambda vrs, n, values: get64(c, vrs, n, values, n)
        self.set_real = lambda vrs, n, values: set64(c, vrs, n, values, n)
        self._flags = [c_bool(), c_bool(), c_bool()]
        self._last = c_double()
        self._refs = [byref(f) for f in self._flags] + [byref(self._last)]

    def setter(self, var_type: str) -> tuple[Setter, type]:
        kind = "Int64" if var_type == "Enumeration" else var_type
        function, c = getattr(self.fmu, f"fmi3Set{kind}"), self.c
        return (lambda vrs, n, values: function(c, vrs, n, values, n)), _FMI3_CTYPES[var_type]

    def initialise(self, before: Callable[[], None], t: float) -> None:
        fmu = self.fmu
        fmu.fmi3Reset(self.c)
        before()
        fmu.enterInitializationMode(startTime=t)
        fmu.exitInitializationMode()

    def advance(self, t: float, dt: float) -> None:
        self.fmu.fmi3DoStep(self.c, t, dt, True, *self._refs)
        if self._flags[1].value:
            raise SolverFailure("the FMU requested termination (fmi3DoStep)")

    def _free_instance(self, fmu: Any) -> None:
        fmu.fmi3FreeInstance(fmu.component)


def open_driver(model: FMUModel, instance_name: str, tolerance: float,
                integrator: str = "cvode") -> Driver:
    """The driver for ``model``'s chosen interface, loaded and instantiated
    (model exchange: integrated by ``integrator``, ``"cvode"`` or ``"dopri5"``)."""
    if model.version == "3.0":
        return CS3Driver(model, instance_name, tolerance)
    if model.interface == "me":
        if integrator == "dopri5":
            return DopriME2Driver(model, instance_name, tolerance)
        return ME2Driver(model, instance_name, tolerance)
    return CS2Driver(model, instance_name, tolerance)
