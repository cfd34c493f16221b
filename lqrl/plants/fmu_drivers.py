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


class ME2Driver(_FMI2):
    """FMI 2.0 model exchange integrated by CVode (BDF) over each sampling period.

    The integrator and the events run in compiled code (:mod:`lqrl.plants.fmu_cvode`);
    the driver's :attr:`handle` and :attr:`memory` (slots of
    :mod:`lqrl.plants.fmu_abi`) are what that code reads, and what the plant's
    handle copies for the compiled loop.
    """

    integrator_name = "CVode"
    #: The integrator's code in the handle (slot ``ME_INTEGRATOR``).
    integrator = 1  # lqrl.plants.fmu_abi.CVODE
    compiled_functions = ("SetReal", "GetReal", "", "Reset", "SetupExperiment",
                          "EnterInitializationMode", "ExitInitializationMode")

    def _load(self, instance_name: str) -> None:
        from lqrl.plants import fmu_abi as fa
        from lqrl.plants.fmu_cvode import new_memory

        self._instantiate(FMU2Model, instance_name)
        md = self.model.md
        self.nx, self.nz = md.numberOfContinuousStates, md.numberOfEventIndicators
        self.needs_step = bool(md.modelExchange.needsCompletedIntegratorStep)
        self.solver: Any = None
        self.continuous = (c_double * max(self.nx, 1))()
        #: What the compiled integrator shares with this side (slots ``M_*``): restart
        #: flag, tolerance, next time event, ...
        self.memory = new_memory(self.tolerance, self.nx)
        self.scratch = np.zeros((9, max(self.nx, 1)))
        #: failure records: of a period, and of the integrator's callbacks
        self.err, self.callback_err = np.zeros(4), np.zeros(4)
        h = np.zeros(fa.PARAMS, dtype=np.int64)
        h[fa.KIND], h[fa.COMP] = fa.ME2, int(self.c.value if hasattr(self.c, "value")
                                              else self.c)
        for slot, function in ((fa.ME_SET_TIME, "SetTime"),
                               (fa.ME_SET_X, "SetContinuousStates"),
                               (fa.ME_GET_X, "GetContinuousStates"),
                               (fa.ME_GET_DX, "GetDerivatives"),
                               (fa.ME_GET_Z, "GetEventIndicators"),
                               (fa.ME_ENTER_EVENT, "EnterEventMode"),
                               (fa.ME_NEW_STATES, "NewDiscreteStates"),
                               (fa.ME_ENTER_CT, "EnterContinuousTimeMode"),
                               (fa.ME_NOMINALS, "GetNominalsOfContinuousStates")):
            h[slot] = self.address(function)
        h[fa.ME_NX], h[fa.ME_NZ] = self.nx, self.nz
        h[fa.ME_COMPLETED] = self.address("CompletedIntegratorStep") if self.needs_step else 0
        h[fa.ME_INTEGRATOR] = self.integrator
        h[fa.ME_ERR] = self.callback_err.ctypes.data
        #: The driver's handle: the ``ME_*`` slots (and CVode's ``CV_*`` slots).
        self.handle = h

    def restart_integration(self) -> None:
        """Restart the integrator at the next period (the held input jumps)."""
        from lqrl.plants.fmu_abi import M_RESTART

        self.memory[M_RESTART] = 1.0

    @property
    def next_event(self) -> float | None:
        """The time of the next time event the FMU announced, or None."""
        from lqrl.plants.fmu_abi import M_EVENT_DEFINED, M_EVENT_TIME

        return float(self.memory[M_EVENT_TIME]) if self.memory[M_EVENT_DEFINED] else None

    def initialise(self, before: Callable[[], None], t: float) -> None:
        from lqrl.plants.fmu_compiled import enter_continuous_time

        self._setup(before, t)
        if not enter_continuous_time(self.handle, self.memory, self.err):
            raise self.failure(self.err)
        self._start_integrator(t)

    def _start_integrator(self, t: float) -> None:
        """CVode's memory, set up at the first initialisation."""
        if self.solver is None:
            from lqrl.plants.fmu_cvode import CVodeSolver

            fmu = self.fmu
            self.solver = CVodeSolver(self.handle, self.nx, self.nz, self.tolerance, t,
                                      get_x=fmu.getContinuousStates,
                                      get_nominals=fmu.getNominalsOfContinuousStates)

    def get_states(self) -> Array[c_double]:
        """The continuous-state vector (a buffer owned by the driver)."""
        self.fmu.fmi2GetContinuousStates(self.c, self.continuous, self.nx)
        return self.continuous

    def set_states(self) -> None:
        """Write :meth:`get_states`'s buffer back into the FMU."""
        self.fmu.fmi2SetContinuousStates(self.c, self.continuous, self.nx)
        self.restart_integration()

    def advance(self, t: float, dt: float) -> None:
        from lqrl.plants.fmu_cvode import advance

        if not advance(self.handle, t, dt, self.memory, self.err):
            raise self.failure(self.err)

    def failure(self, err: np.ndarray) -> Exception:
        """The exception of a failure the compiled integrator or event handling recorded
        in ``err``: :class:`SolverFailure` or :class:`~fmpy.fmi1.FMICallException`."""
        from lqrl.plants import fmu_abi as fa

        status, code, index = (int(v) for v in err[:3])
        if code == fa.F_INTEGRATOR and status < 0:
            if index == fa.I_CVODE:
                return SolverFailure(self.solver.message(status) if self.solver else
                                     f"CVode returned flag {status}")
            if index == fa.I_TIME_EVENT:
                return SolverFailure(f"the FMU defines a time event at t = "
                                     f"{self.next_event:g}; integrator='dopri5' integrates "
                                     "FMUs without events, use integrator='cvode'")
            return SolverFailure(_INTEGRATOR_FAILURES.get(index, "failed"))
        if code == fa.F_EVENT and status < 0:
            return SolverFailure("the FMU asked for an event (fmi2CompletedIntegratorStep); "
                                 "integrator='dopri5' integrates FMUs without events, use "
                                 "integrator='cvode'")
        if code == fa.F_ME_TERMINATE:
            where = "fmi2CompletedIntegratorStep" if index else "fmi2NewDiscreteStates"
            return SolverFailure(f"the FMU requested termination ({where})")
        self.failure_message = self.log[-1] if self.log else None
        name = fa.FUNCTIONS[code]
        if code == fa.F_INTEGRATOR:
            name = "GetNominalsOfContinuousStates" if index == fa.I_NOMINALS else "SetTime"
        return FMICallException(function=self.prefix + name, status=status)

    def close(self) -> None:
        solver, self.solver = self.solver, None
        if solver is not None:
            solver.close()                 # frees CVode's memory before the library goes
        super().close()


#: What a failure code of :func:`lqrl.plants.fmu_dopri.integrate` says.
_INTEGRATOR_FAILURES = {0: "the step-size controller met a non-finite error estimate",
                        1: "the step size fell below 1e-14 of the sampling period",
                        2: "more than 100,000 steps in one sampling period"}


class DopriME2Driver(ME2Driver):
    """FMI 2.0 model exchange without events, integrated in compiled code.

    Dormand-Prince 5(4) (:func:`lqrl.plants.fmu_dopri.integrate`) over each
    sampling period, with the relative tolerance and CVode's absolute
    tolerances (the nominal values of the states times it); its step size is
    carried from period to period and starts afresh at each initialisation.
    For FMUs without event indicators and without time events (an FMU that
    defines a time event at initialisation is refused then).
    """

    integrator_name = "Dormand-Prince"
    integrator = 0  # lqrl.plants.fmu_abi.DOPRI5

    def restart_integration(self) -> None:
        """Nothing: the step size carries on over a jump of the input or the state."""

    def _start_integrator(self, t: float) -> None:
        """Nothing to set up: the integrator is compiled code."""

    def advance(self, t: float, dt: float) -> None:
        from lqrl.plants import fmu_abi as fa
        from lqrl.plants.fmu_dopri import integrate

        if not integrate(self.handle, t, dt, self.memory[fa.M_TOL], self.memory[fa.M_ATOL:],
                         self.memory, self.scratch, self.err):
            raise self.failure(self.err)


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
