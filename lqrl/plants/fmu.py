"""A plant co-simulating an FMI 2.0 co-simulation FMU through fmpy's slave API.

The FMU is extracted into a private temporary folder and instantiated once per
plant; every :meth:`FMUPlant.reset` re-initialises that instance
(``fmi2Reset``, the parameters, the start values of the states, then
``fmi2SetupExperiment`` / ``fmi2EnterInitializationMode`` /
``fmi2ExitInitializationMode``) and every :meth:`FMUPlant.step` is one
``fmi2SetReal`` (inputs), one ``fmi2DoStep`` over ``dt`` and one
``fmi2GetReal`` (states), on value references and ctypes buffers resolved once.

State saturation is the linear plant's: the state read after a step is
clipped to the state box, and when clipping changed it the FMU is
re-initialised at the clipped state (at the current simulated time), so the
next step starts from the saturated state as in
:class:`~lqrl.plants.LinearPlant`. FMI 2.0 allows setting a state only before
initialisation ends, hence the re-initialisation; ``hidden_states`` (e.g. the
DC motor's armature current) are read before it and restored, so hidden
dynamics survive the clipping.

See ``docs/fmu.md`` for the variable mapping and ``models/README.md`` for the
DC motor FMU that the defaults name.
"""

from __future__ import annotations

import shutil
import tempfile
import weakref
import zipfile
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from ctypes import Array, c_double, c_int, c_uint
from pathlib import Path
from typing import Any

import fmpy
import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2False,
    fmi2True,
)
from fmpy.model_description import ModelDescription, ModelVariable

from lqrl._validation import fail
from lqrl.errors import InvalidParameterError, PlantError
from lqrl.plants.base import BoxedPlant
from lqrl.problems.problem import Problem

__all__ = ["DC_MOTOR_HIDDEN", "DC_MOTOR_INPUTS", "DC_MOTOR_STATES", "FMUPlant"]

#: Default input mapping: the DC motor FMU's voltage.
DC_MOTOR_INPUTS: tuple[str, ...] = ("u",)
#: Default state mapping: the DC motor FMU's angle and velocity.
DC_MOTOR_STATES: tuple[str, ...] = ("angle", "velocity")
#: Default hidden states: the DC motor FMU's armature current.
DC_MOTOR_HIDDEN: tuple[str, ...] = ("current",)

_STATUS = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")
_FATAL = 4
_SETTABLE_INITIAL = ("exact", "approx")


def _names(option: str, value: str | Sequence[str]) -> tuple[str, ...]:
    names = (value,) if isinstance(value, str) else tuple(value)
    if not all(isinstance(n, str) and n for n in names):
        raise fail(option, "a sequence of FMU variable names", value)
    return names


def _path_error(expected: str, path: Path, why: str) -> InvalidParameterError:
    return InvalidParameterError(f"path: expected {expected}, got '{path}' ({why})")


class _Model:
    """The model description of an FMU file, with variable lookup by name."""

    def __init__(self, path: str | Path) -> None:
        p = Path(path).expanduser()
        if not p.is_file():
            raise _path_error("an existing FMU file", p, "no such file")
        try:
            with zipfile.ZipFile(p) as zf:
                members = set(zf.namelist())
            md = fmpy.read_model_description(str(p), validate=True)
        except Exception as exc:  # zipfile, lxml and fmpy raise many kinds
            raise _path_error("an FMU (a zip archive with a valid modelDescription.xml)", p,
                              f"{type(exc).__name__}: {exc}") from exc
        if md.fmiVersion != "2.0":
            raise _path_error("an FMI 2.0 FMU", p, f"FMI {md.fmiVersion}")
        if md.coSimulation is None:
            raise _path_error("a co-simulation FMU", p, "model exchange only")
        self.path = p.resolve()
        self.md: ModelDescription = md
        self.identifier: str = md.coSimulation.modelIdentifier
        self.binary = f"binaries/{fmpy.platform}/{self.identifier}{fmpy.sharedLibraryExtension}"
        if self.binary not in members:
            found = sorted({m.split("/")[1] for m in members
                            if m.startswith("binaries/") and m.count("/") >= 2}) or ["none"]
            raise _path_error(f"an FMU with a binary for {fmpy.platform} ({self.binary})", p,
                              f"binaries for {', '.join(found)}; build one with "
                              "'lqrl fmu build'")
        self.variables: dict[str, ModelVariable] = {v.name: v for v in md.modelVariables}

    def lookup(self, option: str, name: str, rule: str,
               ok: Callable[[ModelVariable], bool]) -> ModelVariable:
        """The variable ``name``; an unknown name or a broken ``rule`` raises."""
        var = self.variables.get(name)
        if var is None:
            raise InvalidParameterError(
                f"{option}: expected names of variables of the FMU {self.identifier!r}, got "
                f"{name!r}; its variables are: {', '.join(self.variables)}")
        if not ok(var):
            raise InvalidParameterError(
                f"{option}: expected {rule}, got {name!r} (type {var.type}, causality "
                f"{var.causality}, variability {var.variability}, initial {var.initial})")
        return var

    def settable_reals(self, option: str, names: tuple[str, ...]) -> list[ModelVariable]:
        """Real variables whose start value can be set before initialisation."""
        return [self.lookup(option, n, "a Real variable with an exact or approx start value",
                            lambda v: v.type == "Real" and v.initial in _SETTABLE_INITIAL
                            and v.variability in ("continuous", "discrete"))
                for n in names]


def _coerce(var: ModelVariable, value: Any) -> float | int:
    """``value`` as the number the FMU's type of ``var`` needs (strings allowed)."""
    try:
        if var.type == "Boolean":
            if isinstance(value, (bool, np.bool_)):
                return int(bool(value))
            text = str(value).strip().lower()
            if text not in ("true", "false", "1", "0"):
                raise ValueError(value)
            return int(text in ("true", "1"))
        if var.type in ("Integer", "Enumeration"):
            number = float(value)
            if number != int(number):
                raise ValueError(value)
            return int(number)
        number = float(value)
        if not np.isfinite(number):
            raise ValueError(value)
        return number
    except (TypeError, ValueError, OverflowError):
        kind = {"Boolean": "a Boolean (true, false, 1 or 0)", "Real": "a finite real number"}
        raise fail(f"parameters[{var.name!r}]", kind.get(var.type, "an integer"), value) from None


class _Handle:
    """The FMU instance and its extracted folder; freed once, also by the GC."""

    def __init__(self, model: _Model, instance_name: str) -> None:
        self.log: deque[str] = deque(maxlen=20)
        self.fatal = False
        self.fmu: FMU2Slave | None = None
        self.directory = Path(tempfile.mkdtemp(prefix="lqrl-fmu-"))
        log = self.log

        def logger(env: Any, name: Any, status: int, category: Any, message: Any) -> None:
            label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
            text = message.decode("utf-8", "replace") if message else ""
            log.append(f"[{label}] {text}")

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        try:
            fmpy.extract(model.path, self.directory,
                         include=lambda n: n == "modelDescription.xml" or n.startswith(
                             (f"binaries/{fmpy.platform}/", "resources/")))
            fmu = FMU2Slave(guid=model.md.guid, modelIdentifier=model.identifier,
                            unzipDirectory=str(self.directory), instanceName=instance_name)
            try:
                fmu.instantiate(callbacks=self.callbacks, loggingOn=False)
            except Exception:
                fmu.freeLibrary()
                raise
            self.fmu = fmu
        except Exception as exc:
            self.close()
            detail = f"; FMU log: {self.log[-1]}" if self.log else ""
            raise PlantError(f"FMU {model.identifier!r} from {str(model.path)!r} could not be "
                             f"loaded and instantiated: {exc}{detail}") from exc

    def close(self) -> None:
        fmu, self.fmu = self.fmu, None
        if fmu is not None:
            if not self.fatal:
                fmu.fmi2FreeInstance(fmu.component)
            fmu.freeLibrary()
        shutil.rmtree(self.directory, ignore_errors=True)


def _buffer(ctype: type, values: Sequence[float | int]) -> Array[Any]:
    return (ctype * max(len(values), 1))(*values)


class FMUPlant(BoxedPlant):
    """A plant whose step is one ``fmi2DoStep`` of an FMI 2.0 co-simulation FMU.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file (FMI 2.0 co-simulation with a binary for this platform).
    dt : float
        Sampling period (s): the communication step of every ``fmi2DoStep``.
    state_low, state_high : array_like
        State box; the state is saturated to it after every step (see the module
        docstring for how the FMU is set back to the saturated state).
    input_low, input_high : array_like
        Input box. An input outside it is an error, as for the linear plant.
    input_names : sequence of str
        FMU variables (Real, causality input) receiving the input vector, in order.
    state_names : sequence of str
        FMU variables read as the state vector after every step and whose start
        values :meth:`reset` sets (Real, ``initial`` exact or approx).
    hidden_states : sequence of str
        Further FMU states that are not part of the plant's state: reset to their
        start values by :meth:`reset`, carried over when saturation re-initialises
        the FMU. Pass ``()`` for an FMU without any.
    parameters : mapping, optional
        Start values of FMU parameters (e.g. ``{"use_inductance": True}``), applied
        at every (re-)initialisation; values may be numbers, bools or strings.
    instance_name : str
        Name of the FMU instance in its log messages.

    Raises
    ------
    InvalidParameterError
        Missing file, not an FMI 2.0 co-simulation FMU, no binary for this
        platform, a name that is not an FMU variable (the message lists them), or
        a variable of the wrong kind.
    PlantError
        The FMU cannot be loaded, instantiated or initialised.

    Notes
    -----
    The defaults name the DC motor FMU built by ``lqrl fmu build``
    (``models/README.md``). An error status of an FMU call or a non-finite state
    raises :class:`~lqrl.errors.PlantError` naming the FMI function, the status,
    the simulated time since the last reset and the step index; the recent FMU
    log messages are in :attr:`log`. The instance and its extracted folder are
    freed by :meth:`close` (also on leaving a ``with`` block, and when the plant
    is garbage-collected).
    """

    def __init__(
        self,
        path: str | Path,
        dt: float,
        state_low: np.ndarray,
        state_high: np.ndarray,
        input_low: np.ndarray,
        input_high: np.ndarray,
        *,
        input_names: str | Sequence[str] = DC_MOTOR_INPUTS,
        state_names: str | Sequence[str] = DC_MOTOR_STATES,
        hidden_states: str | Sequence[str] = DC_MOTOR_HIDDEN,
        parameters: Mapping[str, Any] | None = None,
        instance_name: str = "lqrl",
    ) -> None:
        super().__init__(dt, state_low, state_high, input_low, input_high)
        self._slo_list, self._shi_list = self._slo.tolist(), self._shi.tolist()
        self._ilo_list, self._ihi_list = self._ilo.tolist(), self._ihi.tolist()
        n, m = self._slo.size, self._ilo.size
        inputs, states = _names("input_names", input_names), _names("state_names", state_names)
        hidden = _names("hidden_states", hidden_states)
        if len(inputs) != m:
            raise fail("input_names", f"{m} names (one per input)", list(inputs))
        if len(states) != n:
            raise fail("state_names", f"{n} names (one per state)", list(states))
        used = inputs + states + hidden
        if len(set(used)) != len(used):
            raise fail("input_names, state_names, hidden_states", "distinct names", list(used))
        model = _Model(path)
        in_vars = [model.lookup("input_names", s, "a Real variable with causality input",
                                lambda v: v.type == "Real" and v.causality == "input")
                   for s in inputs]
        x_vars = model.settable_reals("state_names", states)
        h_vars = model.settable_reals("hidden_states", hidden)
        by_type: dict[str, list[tuple[int, float | int]]] = {"Real": [], "Integer": [],
                                                               "Boolean": []}
        for key, value in (parameters or {}).items():
            var = model.lookup("parameters", str(key), "a parameter (causality parameter, "
                               "variability fixed or tunable) of type Real, Integer or Boolean",
                               lambda v: v.causality == "parameter"
                               and v.variability in ("fixed", "tunable")
                               and v.type in ("Real", "Integer", "Boolean", "Enumeration"))
            kind = "Integer" if var.type == "Enumeration" else var.type
            by_type[kind].append((var.valueReference, _coerce(var, value)))
        self._model, self._names = model, (inputs, states, hidden)
        self._parameters = dict(parameters or {})
        self._hidden_start = [float(v.start) if v.start is not None else 0.0 for v in h_vars]

        self._handle = _Handle(model, instance_name)
        self._finalizer = weakref.finalize(self, self._handle.close)
        fmu = self._handle.fmu
        assert fmu is not None
        self._c = fmu.component
        self._u_vr = _buffer(c_uint, [v.valueReference for v in in_vars])
        self._x_vr = _buffer(c_uint, [v.valueReference for v in x_vars])
        self._h_vr = _buffer(c_uint, [v.valueReference for v in h_vars])
        self._u_buf, self._x_buf = _buffer(c_double, [0.0] * m), _buffer(c_double, [0.0] * n)
        self._h_buf = _buffer(c_double, self._hidden_start)
        self._u_view = np.ctypeslib.as_array(self._u_buf)[:m]
        self._x_view = np.ctypeslib.as_array(self._x_buf)[:n]
        self._h_view = np.ctypeslib.as_array(self._h_buf)[:len(h_vars)]
        self._m, self._n, self._nh = m, n, len(h_vars)
        setters = {"Real": (fmu.fmi2SetReal, c_double), "Integer": (fmu.fmi2SetInteger, c_int),
                   "Boolean": (fmu.fmi2SetBoolean, c_int)}
        self._param_calls = [
            (setters[kind][0], _buffer(c_uint, [vr for vr, _ in pairs]), len(pairs),
             _buffer(setters[kind][1], [val for _, val in pairs]))
            for kind, pairs in by_type.items() if pairs]
        self._set_real, self._get_real = fmu.fmi2SetReal, fmu.fmi2GetReal
        self._do_step = fmu.fmi2DoStep
        self._t, self._k = 0.0, 0
        starts = np.array([float(v.start) if v.start is not None else 0.0 for v in x_vars])
        try:
            self._initialise(np.clip(starts, self._slo, self._shi), 0.0, carry=False)
        except BaseException:
            self.close()
            raise

    @classmethod
    def for_problem(cls, path: str | Path, problem: Problem, **options: Any) -> FMUPlant:
        """An FMU plant with the sampling period and boxes of ``problem``.

        ``options`` are the keyword arguments of :class:`FMUPlant` (variable
        mapping, ``parameters``, ``instance_name``).
        """
        return cls(path, problem.dt, problem.state_low, problem.state_high, problem.input_low,
                   problem.input_high, **options)

    # -- the Plant contract ----------------------------------------------------------
    def reset(self, x0: np.ndarray) -> np.ndarray:
        """Re-initialise the FMU at state ``x0`` (inside the state box), time 0."""
        x = self._checked_x0(x0)
        self._check_open()
        self._initialise(x, 0.0, carry=False)
        self._t, self._k = 0.0, 0
        self._call("fmi2GetReal", self._get_real, self._x_vr, self._n, self._x_buf)
        if any(abs(got - want) > 1e-12 * (1.0 + abs(want))
               for got, want in zip(self._x_buf, x.tolist())):
            raise PlantError(
                f"FMU {self._model.identifier!r} did not take the start values of "
                f"{list(self._names[1])}: set {x}, read {self._x_view} after initialisation")
        return x.copy()

    def step(self, u: np.ndarray) -> np.ndarray:
        """Apply ``u`` for one sampling period and return the saturated next state."""
        u = np.asarray(u, dtype=float).reshape(-1)
        if u.shape != self._ilo.shape:
            raise InvalidParameterError(f"u: expected shape {self._ilo.shape}, got shape {u.shape}")
        self._u_view[:] = u
        # plain-float loops: for a handful of values they are several times faster than numpy
        for value, low, high in zip(self._u_buf, self._ilo_list, self._ihi_list):
            if not low <= value <= high:
                raise fail("u", f"an input inside [{self._ilo_list}, {self._ihi_list}]", u)
        self._check_open()
        c, t = self._c, self._t
        try:
            self._set_real(c, self._u_vr, self._m, self._u_buf)
            self._do_step(c, t, self._dt, fmi2True)
            self._get_real(c, self._x_vr, self._n, self._x_buf)
        except FMICallException as exc:
            raise self._error(exc.function, exc.status) from None
        x = self._x_buf[:]
        clipped = False
        for i, (value, low, high) in enumerate(zip(x, self._slo_list, self._shi_list)):
            if not low <= value <= high:
                if not np.isfinite(value):
                    raise self._error("fmi2GetReal", 0, f"non-finite output "
                                      f"{self._names[1][i]} = {value}")
                x[i] = low if value < low else high
                clipped = True
        self._t, self._k = t + self._dt, self._k + 1
        state = np.array(x)
        if clipped:
            self._initialise(state, self._t, carry=True)
        return state

    def close(self) -> None:
        """Free the FMU instance and delete its extracted folder (idempotent)."""
        self._finalizer()

    # -- extras ------------------------------------------------------------------
    @property
    def path(self) -> Path:
        """The FMU file."""
        return self._model.path

    @property
    def variables(self) -> tuple[str, ...]:
        """Names of all variables of the FMU."""
        return tuple(self._model.variables)

    @property
    def log(self) -> tuple[str, ...]:
        """The FMU's most recent log messages (at most 20)."""
        return tuple(self._handle.log)

    @property
    def directory(self) -> Path:
        """The folder the FMU was extracted into (deleted by :meth:`close`)."""
        return self._handle.directory

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return not self._finalizer.alive

    def __getstate__(self) -> dict[str, Any]:
        raise TypeError("an FMUPlant holds a loaded FMU instance and cannot be pickled; send "
                        "the plant spec 'fmu:PATH' to the worker and build the plant there "
                        "with lqrl.plants.spec.make_plant")

    def __repr__(self) -> str:
        inputs, states, hidden = self._names
        return (f"FMUPlant({str(self._model.path)!r}, dt={self._dt}, input_names={inputs}, "
                f"state_names={states}, hidden_states={hidden}, parameters={self._parameters})")

    # -- internals ----------------------------------------------------------------
    def _check_open(self) -> None:
        if self.closed:
            raise PlantError(f"FMUPlant of {str(self._model.path)!r} is closed")
        if self._handle.fatal:
            raise PlantError(f"FMU {self._model.identifier!r} reported fmi2Fatal earlier; it "
                             "cannot be used any more, close it")

    def _error(self, function: str, status: int, what: str = "") -> PlantError:
        label = _STATUS[status] if 0 <= status < len(_STATUS) else "illegal status"
        if status >= _FATAL:
            self._handle.fatal = True
        log = self._handle.log
        detail = f"; FMU log: {log[-1]}" if log else ""
        what = f" ({what})" if what else ""
        return PlantError(
            f"FMU {self._model.identifier!r}: {function} returned status {status} ({label})"
            f"{what} at t = {self._t:.6g} s, step index {self._k} since the last reset{detail}")

    def _call(self, function: str, call: Callable[..., int], *args: Any) -> None:
        try:
            call(self._c, *args)
        except FMICallException as exc:
            raise self._error(function, exc.status) from None

    def _initialise(self, x: np.ndarray, t: float, *, carry: bool) -> None:
        """``fmi2Reset``, parameters, start values ``x`` (and hidden states), init at ``t``."""
        fmu = self._handle.fmu
        assert fmu is not None
        if self._nh:
            if carry:
                self._call("fmi2GetReal", self._get_real, self._h_vr, self._nh, self._h_buf)
            else:
                self._h_view[:] = self._hidden_start
        self._call("fmi2Reset", fmu.fmi2Reset)
        for setter, vrs, count, values in self._param_calls:
            self._call(setter.__name__, setter, vrs, count, values)
        self._x_view[:] = x
        self._call("fmi2SetReal", self._set_real, self._x_vr, self._n, self._x_buf)
        if self._nh:
            self._call("fmi2SetReal", self._set_real, self._h_vr, self._nh, self._h_buf)
        self._call("fmi2SetupExperiment", fmu.fmi2SetupExperiment, fmi2False, 0.0, t, fmi2False,
                   0.0)
        self._call("fmi2EnterInitializationMode", fmu.fmi2EnterInitializationMode)
        self._call("fmi2ExitInitializationMode", fmu.fmi2ExitInitializationMode)

