"""A plant stepping an FMU: FMI 2.0 co-simulation or model exchange, FMI 3.0 co-simulation.

The FMU is extracted into a private temporary folder and instantiated once per
plant (:mod:`lqrl.plants.fmu_drivers`). Every :meth:`FMUPlant.reset`
re-initialises that instance: reset, the parameters, the initial state — as
start values of the state variables or, for FMUs whose states are outputs that
cannot be started (``initial="calculated"``), as the values of *start
parameters* — then initialisation. Every :meth:`FMUPlant.step` sets the inputs,
advances one sampling period with them held (``fmi2DoStep``, ``fmi3DoStep``,
or CVode over a model-exchange FMU) and reads the states.

State saturation is the linear plant's: the state read after a step is
clipped to the state box, and when clipping changed it the FMU continues from
the clipped state, as in :class:`~lqrl.plants.LinearPlant`. A model-exchange
FMU whose state variables are its continuous states gets the clipped values
through ``fmi2SetContinuousStates``; otherwise the FMU is re-initialised at the
clipped state at the current simulated time (FMI lets an importer set a state
only before initialisation ends), with the ``hidden_states`` (e.g. the DC
motor's armature current) read before and restored, so hidden dynamics survive
the clipping.

See ``docs/fmu.md`` for the variable mapping and the plant-spec grammar, and
``models/README.md`` for the DC motor FMU that the defaults name.
"""

from __future__ import annotations

import ctypes
import functools
import weakref
from collections.abc import Callable, Mapping, Sequence
from ctypes import Array, c_double, c_uint
from pathlib import Path
from typing import Any

import numpy as np
from fmpy.fmi1 import FMICallException

from lqrl._validation import fail
from lqrl.errors import PlantError
from lqrl.plants.base import BoxedPlant
from lqrl.plants.capabilities import CompiledFMU
from lqrl.plants.fmu_drivers import (
    FATAL,
    ME2Driver,
    SolverFailure,
    open_driver,
)
from lqrl.plants.fmu_mapping import check_names
from lqrl.plants.fmu_model import (
    FMUModel,
)
from lqrl.plants.fmu_tables import FMUTransitions
from lqrl.problems.problem import Problem

__all__ = ["DC_MOTOR_HIDDEN", "DC_MOTOR_INPUTS", "DC_MOTOR_STATES", "BatchFMUPlant", "FMUPlant"]

#: Default input mapping: the DC motor FMU's voltage.
DC_MOTOR_INPUTS: tuple[str, ...] = ("u",)
#: Default state mapping: the DC motor FMU's angle and velocity.
DC_MOTOR_STATES: tuple[str, ...] = ("angle", "velocity")
#: Default hidden states: the DC motor FMU's armature current.
DC_MOTOR_HIDDEN: tuple[str, ...] = ("current",)

#: Relative difference allowed between ``x0`` and the state observed after a reset.
_RESET_TOLERANCE = 1e-9


def _buffer(ctype: type, values: Sequence[float | int]) -> Array[Any]:
    return (ctype * max(len(values), 1))(*values)


class FMUPlant(BoxedPlant):
    """A plant whose step is one sampling period of an FMU.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file, with a binary for this platform.
    dt : float
        Sampling period (s): the communication step (co-simulation) or the
        integration interval (model exchange) of every step.
    state_low, state_high : array_like
        State box; the state is saturated to it after every step (see the module
        docstring for how the FMU continues from the saturated state).
    input_low, input_high : array_like
        Input box. An input outside it is an error, as for the linear plant.
    input_names : sequence of str
        FMU variables (Real, causality input) receiving the input vector, in order
        (or ``actuate(u)``'s result).
    state_names : sequence of str
        FMU variables read as the state vector after every step (or passed to
        ``observe``). Without ``start_parameters`` their start values are the
        initial state, so they need ``initial`` exact or approx.
    hidden_states : sequence of str
        Further FMU states that are not part of the plant's state: reset to their
        start values by :meth:`reset`, carried over when saturation re-initialises
        the FMU. Pass ``()`` for an FMU without any.
    parameters : mapping, optional
        Start values of FMU parameters (e.g. ``{"use_inductance": True}``), applied
        at every (re-)initialisation; values may be numbers, bools or strings.
    start_parameters : sequence of str, optional
        Real parameters through which the FMU takes its initial state, one per
        state in state order (e.g. ``("theta0", "omega0")``). :meth:`reset` sets
        them to ``x0``; the state variables may then be outputs with
        ``initial="calculated"``.
    hidden_start_parameters : sequence of str, optional
        Likewise for ``hidden_states``, one per hidden state.
    observe : callable, optional
        ``observe(outputs) -> x``: the plant state from the values of
        ``state_names`` (a float array), e.g. a unit conversion or a
        reordering. Default: the values themselves.
    actuate : callable, optional
        ``actuate(u) -> inputs``: the values of ``input_names`` for the plant
        input ``u`` (checked against the input box before). Default: ``u``.
    interface : {"auto", "cs", "me"}
        ``"cs"``: co-simulation (FMI 2.0 or 3.0); ``"me"``: FMI 2.0 model
        exchange integrated by CVode; ``"auto"``: co-simulation if the FMU has
        it, else model exchange.
    tolerance : float
        Relative tolerance of CVode for model exchange (absolute: this times
        the nominal values of the states); unused for co-simulation.
    instance_name : str
        Name of the FMU instance in its log messages.
    integrator : {"cvode", "dopri5"}
        Model exchange only: ``"cvode"`` (the CVode of fmpy's SUNDIALS, BDF,
        events handled, with compiled callbacks), or ``"dopri5"``, an explicit
        Dormand-Prince 5(4) integrator with the same tolerances, for FMUs
        without event indicators and time events. Both run in compiled code
        and let the compiled loop step the FMU where the plant's states are
        continuous states of the FMU.

    Raises
    ------
    InvalidParameterError
        Missing file, an FMI version or interface that cannot be used, no binary
        for this platform, a name that is not an FMU variable (the message lists
        them), or a variable of the wrong kind.
    PlantError
        The FMU cannot be loaded, instantiated or initialised.

    Notes
    -----
    The defaults name the DC motor FMU built by ``lqrl fmu build``
    (``models/README.md``). An error status of an FMU call, a failure of the
    integrator or a non-finite state raises :class:`~lqrl.errors.PlantError`
    naming the FMI function, the status, the simulated time since the last
    reset and the step index; the recent FMU log messages are in :attr:`log`.
    The instance and its extracted folder are freed by :meth:`close` (also on
    leaving a ``with`` block, and when the plant is garbage-collected).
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
        start_parameters: str | Sequence[str] | None = None,
        hidden_start_parameters: str | Sequence[str] | None = None,
        observe: Callable[[np.ndarray], Any] | None = None,
        actuate: Callable[[np.ndarray], Any] | None = None,
        interface: str = "auto",
        tolerance: float = 1e-11,
        instance_name: str = "lqrl",
        integrator: str = "cvode",
    ) -> None:
        super().__init__(dt, state_low, state_high, input_low, input_high)
        self._recipe = (Path(path), float(dt), self._slo.copy(), self._shi.copy(),
                        self._ilo.copy(), self._ihi.copy(), dict(
                            input_names=input_names, state_names=state_names,
                            hidden_states=hidden_states, parameters=dict(parameters or {}),
                            start_parameters=start_parameters,
                            hidden_start_parameters=hidden_start_parameters, observe=observe,
                            actuate=actuate, interface=interface, tolerance=tolerance,
                            instance_name=instance_name, integrator=integrator))
        self._slo_list, self._shi_list = self._slo.tolist(), self._shi.tolist()
        n = self._slo.size
        if not (isinstance(tolerance, (int, float)) and 0 < tolerance < 1):
            raise fail("tolerance", "a number in (0, 1)", tolerance)
        if integrator not in ("cvode", "dopri5"):
            raise fail("integrator", "'cvode' or 'dopri5'", integrator)
        names = check_names(n, self._ilo.size, input_names=input_names,
                            state_names=state_names, hidden_states=hidden_states,
                            parameters=dict(parameters or {}),
                            start_parameters=start_parameters,
                            hidden_start_parameters=hidden_start_parameters,
                            observe=observe, actuate=actuate)
        model = FMUModel(path, interface)
        variables = names.lookup(model, dict(parameters or {}))
        in_vars, x_vars, h_vars = variables.inputs, variables.states, variables.hidden
        s_vars, hs_vars = variables.starts, variables.hidden_starts
        self._model = model
        self._names = (names.inputs, names.states, names.hidden)
        self._starts = (names.starts, names.hidden_starts)
        self._parameters = dict(parameters or {})
        self._observe, self._actuate = observe, actuate
        self._hidden_start = variables.hidden_start

        if integrator == "dopri5" and model.interface == "me" and (
                model.md.numberOfEventIndicators):
            raise fail("integrator", "'cvode' for an FMU with event indicators ('dopri5' "
                       "integrates FMUs without events)",
                       f"'dopri5' for {model.identifier!r} with "
                       f"{model.md.numberOfEventIndicators} event indicators")
        self._driver = open_driver(model, instance_name, float(tolerance), integrator)
        self._finalizer = weakref.finalize(self, self._driver.close)
        driver = self._driver
        self._u_vr = _buffer(c_uint, [v.valueReference for v in in_vars])
        self._x_vr = _buffer(c_uint, [v.valueReference for v in x_vars])
        self._h_vr = _buffer(c_uint, [v.valueReference for v in h_vars])
        self._xs_vr = _buffer(c_uint, [v.valueReference for v in (s_vars or x_vars)])
        self._hs_vr = _buffer(c_uint, [v.valueReference for v in (hs_vars or h_vars)])
        self._nu, self._nx, self._nh = len(in_vars), len(x_vars), len(h_vars)
        self._u_buf, self._x_buf = _buffer(c_double, [0.0] * self._nu), _buffer(
            c_double, [0.0] * self._nx)
        self._s_buf = _buffer(c_double, [0.0] * n)
        self._h_buf = _buffer(c_double, self._hidden_start)
        self._n = n
        self._param_calls = []
        self._param_kinds = list(variables.parameters)
        for kind, pairs in variables.parameters.items():
            setter, ctype = driver.setter(kind)
            self._param_calls.append((setter, _buffer(c_uint, [vr for vr, _ in pairs]),
                                      len(pairs), _buffer(ctype, [val for _, val in pairs])))
        self._set_real, self._get_real = driver.set_real, driver.get_real
        self._advance = driver.advance
        # model exchange: clip the continuous states in place when they are the state
        self._direct: list[int] | None = None
        self._restart_on_change = driver if isinstance(driver, ME2Driver) else None
        if isinstance(driver, ME2Driver) and names.starts is None and observe is None:
            index = model.state_index()
            if all(name in index for name in names.states):
                self._direct = [index[name] for name in names.states]
        #: [time since the last reset, steps since the last reset]; the compiled steps
        #: advance it too (:class:`~lqrl.plants.capabilities.CompiledFMU`)
        self._clock = np.zeros(2)
        self._handle: np.ndarray | None = None
        self._transitions = FMUTransitions(self)
        self._fmu_state: np.ndarray | None = None
        try:
            self._initialise(np.clip(variables.initial, self._slo, self._shi), 0.0,
                             carry=False)
        except BaseException:
            self.close()
            raise
        if type(self) is FMUPlant and self._batch_eligible():
            self.__class__ = BatchFMUPlant

    @classmethod
    def for_problem(cls, path: str | Path, problem: Problem, **options: Any) -> FMUPlant:
        """An FMU plant with the sampling period and boxes of ``problem``.

        ``options`` are the keyword arguments of :class:`FMUPlant` (variable
        mapping, ``parameters``, start parameters, ``observe``/``actuate``,
        ``interface``, ``tolerance``, ``instance_name``).

        Parameters
        ----------
        path : path-like
            The FMU file.
        problem : Problem
            Supplies the sampling period and the boxes.
        **options
            Any other keyword of :class:`FMUPlant` (variable mapping, parameters, interface).

        """
        return cls(path, problem.dt, problem.state_low, problem.state_high, problem.input_low,
                   problem.input_high, **options)

    # -- the Plant contract ----------------------------------------------------------
    def reset(self, x0: np.ndarray) -> np.ndarray:
        """Re-initialise the FMU at state ``x0`` (inside the state box), time 0.

        Returns the state observed after initialisation, which must equal ``x0``
        (to a relative 1e-9): an FMU that ignored its start values or start
        parameters raises :class:`~lqrl.errors.PlantError`.
        """
        x = self._checked_x0(x0)
        self._check_open()
        self._initialise(x, 0.0, carry=False)
        self._clock[:] = 0.0
        self._call("GetReal", self._get_real, self._x_vr, self._nx, self._x_buf)
        got = self._observed()
        if not np.all(np.abs(got - x) <= _RESET_TOLERANCE * (1.0 + np.abs(x))):
            via = (f"start parameters {list(self._starts[0])}" if self._starts[0]
                   else f"start values of {list(self._names[1])}")
            raise PlantError(
                f"FMU {self._model.identifier!r} did not take the initial state through the "
                f"{via}: set {x}, observed {got} after initialisation")
        return np.clip(got, self._slo, self._shi)

    def step(self, u: np.ndarray) -> np.ndarray:
        """Apply ``u`` for one sampling period and return the saturated next state."""
        u = self._checked_u(u)
        values = u.tolist()
        if self._actuate is not None:
            values = self._inputs(u)
        self._check_open()
        if self._restart_on_change is not None and self._u_buf[:self._nu] != values:
            self._restart_on_change.restart_integration()  # the held input jumps
        self._u_buf[:self._nu] = values
        t = float(self._clock[0])
        try:
            self._set_real(self._u_vr, self._nu, self._u_buf)
            self._advance(t, self._dt)
            self._get_real(self._x_vr, self._nx, self._x_buf)
        except FMICallException as exc:
            raise self._error(exc.function, exc.status) from None
        except SolverFailure as exc:
            raise self._error(self._driver.integrator_name, -1, str(exc)) from None
        x = self._x_buf[:self._nx] if self._observe is None else self._observed().tolist()
        clipped = False
        for i, (value, low, high) in enumerate(zip(x, self._slo_list, self._shi_list)):
            if not low <= value <= high:
                if not np.isfinite(value):
                    name = self._names[1][i] if self._observe is None else f"x[{i}]"
                    raise self._error("GetReal", 0, f"non-finite output {name} = {value}")
                x[i] = low if value < low else high
                clipped = True
        t_next = t + self._dt
        self._clock[0], self._clock[1] = t_next, self._clock[1] + 1.0
        state = np.array(x)
        if clipped:
            if self._direct is not None:
                self._clip_continuous(state)
            else:
                self._initialise(state, t_next, carry=True)
        return state

    def close(self) -> None:
        """Free the FMU instance and delete its extracted folder (idempotent)."""
        self._handle = None
        self._transitions.close()
        self._finalizer()

    # -- compiled steps ----------------------------------------------------------------
    def compiled_fmu(self, actions: np.ndarray) -> CompiledFMU | None:
        """The FMU as compiled code steps it (:mod:`lqrl.plants.fmu_compiled`), or None.

        Offered for FMUs without ``observe`` and ``actuate`` when every row of
        ``actions`` lies in the input box (model exchange: where the plant's
        states are continuous states of the FMU, without start parameters):
        then a compiled step makes the calls :meth:`step` makes, in its order,
        with the same values. Python callables are stepped by :meth:`step`.

        Parameters
        ----------
        actions : ndarray, shape (n_actions, ninputs)
            The inputs the compiled steps will apply.
        """
        acts = np.asarray(actions, dtype=float)
        me = isinstance(self._driver, ME2Driver)
        if me and self._direct is None:
            return None
        if (self._observe is not None or self._actuate is not None or self.closed
                or not self._driver.compiled_functions or self._driver.fatal
                or acts.ndim != 2 or acts.shape[1] != self._nu
                or not (np.all(acts >= self._ilo) and np.all(acts <= self._ihi))):
            return None
        if self._handle is None:
            self._handle = self._build_handle()
        memory, scratch = (self._driver.memory, self._driver.scratch) if me else (
            np.zeros(1), np.empty((1, 1)))
        return CompiledFMU(self._handle, np.array([*self._hidden_start, 0.0]), self._clock,
                           self._dt, self._slo, self._shi, memory, scratch,
                           self._state_functions())

    def compiled_failure(self, err: np.ndarray) -> Exception:
        """The :class:`~lqrl.errors.PlantError` :meth:`step` raises for the failure a
        compiled step recorded in ``err``.

        Parameters
        ----------
        err : ndarray
            The compiled step's failure record: status, failure code, index and value.
        """
        from lqrl.plants import fmu_abi as fc

        status, code, index = (int(v) for v in err[:3])
        driver = self._driver
        if isinstance(driver, ME2Driver) and code in fc.ME_FAILURES:
            exc = driver.failure(err)
            if isinstance(exc, SolverFailure):
                return self._error(driver.integrator_name, -1, str(exc))
            return self._error(exc.function, exc.status)
        if code == fc.F_NONFINITE:
            return self._error("GetReal", 0, f"non-finite output {self._names[1][index]} = "
                               f"{float(err[3])}")
        if code == fc.F_TERMINATE:
            return self._error("DoStep", -1, "the FMU requested termination (fmi3DoStep)")
        if code in (fc.F_GET_FMU_STATE, fc.F_SET_FMU_STATE):
            name = fc.FUNCTIONS[code]
            if driver.prefix == "fmi3":
                name = name.replace("FMUstate", "FMUState")
            return self._error(driver.prefix + name, status)
        setter, getter = driver.compiled_functions[:2]
        name = {fc.F_SET_INPUT: setter, fc.F_SET_START: setter, fc.F_GET_STATE: getter,
                fc.F_GET_HIDDEN: getter}.get(code, fc.FUNCTIONS[code])
        if code == fc.F_SET_PARAM:
            name = driver.setter_name(self._param_kinds[index])
        return self._error(driver.prefix + name, status)

    #: The batch step re-initialises an FMU instance at every row: a model of
    #: :meth:`step` (whose FMU may carry integrator state from step to step), not
    #: :meth:`step` itself, so the scorer keeps simulating trajectories.
    batch_step_is_step = False

    def transition_table(self, x: np.ndarray, levels: np.ndarray) -> np.ndarray:
        """The state :meth:`step` returns under each of ``levels`` right after
        :meth:`reset` at each row of ``x``: shape (M, L, n).

        Implements :class:`~lqrl.plants.capabilities.SupportsTransitionTable` (the
        transitions of value iteration's grid). The pairs are made on a second
        instance of the FMU (opened on first use, closed with the plant); the
        plant's own instance is untouched. Where compiled code steps the FMU
        (:meth:`compiled_fmu`), each row is initialised once and checked as
        :meth:`reset` checks it; a co-simulation FMU that can get and set its
        FMU state (``canGetAndSetFMUstate``) is restored to it before each
        further level, another one re-initialised; a model-exchange FMU gets
        its continuous states and time back (and is initialised again after a
        level in which an event happened, since events change it). Any
        other FMU plant makes ``reset`` and ``step`` for every pair. The numbers
        are those of ``reset(x[i])`` then ``step(levels[l])`` in every case.

        Hidden states (``hidden_states``) start each pair at the values
        :meth:`reset` gives them: the table is the transition of the plant's
        state only where they do not carry information from step to step
        (:attr:`transition_table_source` names them).

        Parameters
        ----------
        x : ndarray, shape (M, nstates)
            The states to reset at, inside the state box.
        levels : ndarray, shape (L, ninputs)
            The inputs, inside the input box.

        Returns
        -------
        ndarray, shape (M, L, nstates)
            The saturated next state of every pair.

        Raises
        ------
        InvalidParameterError
            A row outside the state box, a level outside the input box, wrong shapes.
        PlantError
            The FMU fails, or does not take a row as its initial state (the
            message names the pair).
        """
        self._check_open()
        return self._transitions.table(x, levels)

    @property
    def transition_table_source(self) -> str:
        """How :meth:`transition_table` makes its pairs, and the hidden states it
        starts at their reset values."""
        return self._transitions.source()

    def _state_functions(self) -> np.ndarray:
        """Addresses of the FMU-state functions (get, set, free) of a co-simulation FMU
        that declares ``canGetAndSetFMUstate``, else zeros."""
        if self._fmu_state is None:
            self._fmu_state = np.zeros(3, dtype=np.int64)
            kind = self._model.md.coSimulation
            if self.interface == "cs" and kind is not None and kind.canGetAndSetFMUstate:
                case = "FMUState" if self._driver.prefix == "fmi3" else "FMUstate"
                try:
                    self._fmu_state[:] = [self._driver.address(f"{verb}{case}")
                                          for verb in ("Get", "Set", "Free")]
                except AttributeError:      # declared but not exported: re-initialise
                    self._fmu_state[:] = 0
                if not self._fmu_state.all():
                    self._fmu_state[:] = 0
        return self._fmu_state

    def _batch_eligible(self) -> bool:
        return not self._nh and self.interface == "cs" and self.compiled_fmu(
            self._ilo[None, :]) is not None

    def factory(self) -> Callable[[], FMUPlant]:
        """A picklable callable that builds this plant anew (in another process:
        the FMU file must be at the same path there), for process pools.

        Raises :class:`TypeError` when pickled if ``observe`` or ``actuate`` is a
        callable that does not pickle (a lambda).
        """
        path, dt, slo, shi, ilo, ihi, options = self._recipe
        return functools.partial(FMUPlant, path, dt, slo, shi, ilo, ihi, **options)

    def _build_handle(self) -> np.ndarray:
        from lqrl.plants import fmu_abi as fc

        driver = self._driver
        fns = [driver.address(f) if f else 0 for f in driver.compiled_functions]
        h = np.zeros(fc.PARAMS + 4 * len(self._param_calls) + len(self._direct or ()),
                     dtype=np.int64)
        h[fc.KIND] = fc.FMI2 if driver.prefix == "fmi2" else fc.FMI3
        if isinstance(driver, ME2Driver):
            h[fc.KIND] = fc.ME2
            slots = list(fc.ME_SLOTS)
            h[slots] = driver.handle[slots]
            h[fc.ME_INDEX] = fc.PARAMS + 4 * len(self._param_calls)
            h[h[fc.ME_INDEX]:] = self._direct
        h[fc.COMP] = int(driver.c.value if hasattr(driver.c, "value") else driver.c)
        h[fc.SET_REAL:fc.EXIT + 1] = fns
        addr = ctypes.addressof
        h[fc.U_VR], h[fc.NU], h[fc.U_LAST] = addr(self._u_vr), self._nu, addr(self._u_buf)
        h[fc.X_VR], h[fc.NX] = addr(self._x_vr), self._nx
        h[fc.H_VR], h[fc.NH] = addr(self._h_vr), self._nh
        h[fc.XS_VR], h[fc.HS_VR], h[fc.N] = addr(self._xs_vr), addr(self._hs_vr), self._n
        h[fc.HIDDEN_PARAMS] = int(self._starts[1] is not None)
        h[fc.NPARAM] = len(self._param_calls)
        for p, (kind, (_, vrs, count, values)) in enumerate(zip(self._param_kinds,
                                                                 self._param_calls)):
            q = fc.PARAMS + 4 * p
            h[q:q + 4] = (driver.address(driver.setter_name(kind)), addr(vrs), count,
                          addr(values))
        return h

    # -- extras ------------------------------------------------------------------
    @property
    def path(self) -> Path:
        """The FMU file."""
        return self._model.path

    @property
    def interface(self) -> str:
        """The interface in use: ``"cs"`` or ``"me"``."""
        return self._model.interface

    @property
    def fmi_version(self) -> str:
        """The FMU's FMI version (``"2.0"`` or ``"3.0"``)."""
        return self._model.version

    @property
    def variables(self) -> tuple[str, ...]:
        """Names of all variables of the FMU."""
        return tuple(self._model.variables)

    @property
    def hidden_states(self) -> tuple[str, ...]:
        """The FMU variables that are hidden states (``hidden_states``)."""
        return self._names[2]

    @property
    def log(self) -> tuple[str, ...]:
        """The FMU's most recent log messages (at most 20)."""
        return tuple(self._driver.log)

    @property
    def directory(self) -> Path:
        """The folder the FMU was extracted into (deleted by :meth:`close`)."""
        return self._driver.directory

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
        starts = "" if self._starts[0] is None else f", start_parameters={self._starts[0]}"
        return (f"FMUPlant({str(self._model.path)!r}, dt={self._dt}, "
                f"interface={self.interface!r}, input_names={inputs}, state_names={states}, "
                f"hidden_states={hidden}{starts}, parameters={self._parameters})")

    # -- internals ----------------------------------------------------------------
    def _observed(self) -> np.ndarray:
        """The plant state from the values read into the state buffer."""
        raw = np.array(self._x_buf[:self._nx])
        if self._observe is None:
            return raw
        x = np.asarray(self._observe(raw), dtype=float).reshape(-1)
        if x.shape != (self._n,):
            raise fail("observe", f"a callable returning {self._n} state values", x)
        return x

    def _inputs(self, u: np.ndarray) -> list[float]:
        values = np.asarray(self._actuate(u.copy()), dtype=float).reshape(-1)  # type: ignore[misc]
        if values.shape != (self._nu,) or not np.all(np.isfinite(values)):
            raise fail("actuate", f"a callable returning {self._nu} finite input values",
                       values)
        return values.tolist()

    def _check_open(self) -> None:
        if self.closed:
            raise PlantError(f"FMUPlant of {str(self._model.path)!r} is closed")
        if self._driver.fatal:
            raise PlantError(f"FMU {self._model.identifier!r} reported a fatal error earlier; "
                             "it cannot be used any more, close it")

    def _error(self, function: str, status: int, what: str = "") -> PlantError:
        driver = self._driver
        if function in ("GetReal", "DoStep"):
            function = driver.prefix + function
        label = driver.status_label(status) if status >= 0 else ""
        if status >= FATAL:
            driver.fatal = True
        message = driver.failure_message or (driver.log[-1] if driver.log else None)
        detail = f"; FMU log: {message}" if message else ""
        what = f" ({what})" if what else ""
        returned = f" returned status {status} ({label})" if status >= 0 else " failed"
        return PlantError(
            f"FMU {self._model.identifier!r}: {function}{returned}{what} at "
            f"t = {self._clock[0]:.6g} s, step index {int(self._clock[1])} since the last "
            f"reset{detail}")

    def _call(self, function: str, call: Callable[..., Any], *args: Any) -> None:
        try:
            call(*args)
        except FMICallException as exc:
            raise self._error(exc.function, exc.status) from None
        except SolverFailure as exc:
            raise self._error(function, -1, str(exc)) from None

    def _clip_continuous(self, state: np.ndarray) -> None:
        """Model exchange: write the clipped state into the continuous-state vector."""
        driver = self._driver
        assert isinstance(driver, ME2Driver) and self._direct is not None
        try:
            buffer = driver.get_states()
            for i, value in zip(self._direct, state.tolist()):
                buffer[i] = value
            driver.set_states()
        except FMICallException as exc:
            raise self._error(exc.function, exc.status) from None

    def _initialise(self, x: np.ndarray, t: float, *, carry: bool) -> None:
        """Reset, parameters, initial state ``x`` (and hidden states), initialise at ``t``."""
        hidden_params = self._starts[1] is not None
        if self._nh:
            if carry:
                self._call("GetReal", self._get_real, self._h_vr, self._nh, self._h_buf)
            else:
                self._h_buf[:self._nh] = self._hidden_start
        self._s_buf[:self._n] = x.tolist()
        set_real = self._set_real

        def before() -> None:
            for setter, vrs, count, values in self._param_calls:
                setter(vrs, count, values)
            set_real(self._xs_vr, self._n, self._s_buf)
            if self._nh and (carry or not hidden_params):
                set_real(self._hs_vr, self._nh, self._h_buf)

        self._call("initialise", functools.partial(self._driver.initialise, before, t))


class BatchFMUPlant(FMUPlant):
    """An :class:`FMUPlant` that also steps many states at once.

    :class:`FMUPlant` makes its instances of this class when their FMU is stepped
    by compiled code (:meth:`FMUPlant.compiled_fmu`) and has no hidden states,
    so the next state is a function of the plant's state and input alone; it
    then implements :class:`~lqrl.plants.capabilities.SupportsBatchSteps` for
    solvers that need the transition of many states (value iteration).
    """

    def batch_step(self, x: np.ndarray, u: np.ndarray, t: float = 0.0) -> np.ndarray:
        """The next states of the rows of ``x`` (M, n) under ``u`` (M, m) held for one
        period from time ``t``, clipped to the state box.

        Each row initialises a second instance of the FMU (opened on first use,
        closed with the plant) at the row's state and time ``t`` and makes one
        compiled step; the plant's own instance is untouched. States outside
        the state box and inputs outside the input box are refused.
        """
        self._check_open()
        return self._transitions.batch_step(x, u, t)
