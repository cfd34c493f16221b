"""How an FMU plant's vectors map onto the FMU's variables.

:class:`~lqrl.plants.fmu.FMUPlant` names FMU variables for its input, its
state, its hidden states and the parameters through which the FMU may take
its initial state. :func:`check_names` checks the names themselves (counts,
distinctness) before the FMU is opened; :meth:`PlantNames.lookup` finds them
in the FMU's model description with the kind of variable each role needs,
and the parameter values' types.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lqrl._validation import fail
from lqrl.plants.fmu_model import (
    REAL_TYPES,
    FMUModel,
    coerce,
    is_parameter,
    is_readable_real,
    is_settable_state,
)

__all__ = ["PlantNames", "PlantVariables", "check_names"]


def _names(option: str, value: str | Sequence[str]) -> tuple[str, ...]:
    names = (value,) if isinstance(value, str) else tuple(value)
    if not all(isinstance(n, str) and n for n in names):
        raise fail(option, "a sequence of FMU variable names", value)
    return names


@dataclass(frozen=True)
class PlantVariables:
    """The FMU variables of each role (fmpy's ``ScalarVariable``\\ s), in order.

    ``starts``/``hidden_starts`` are the start parameters (empty without them);
    ``parameters`` groups the parameter values by FMU type, as
    ``(value reference, value)`` pairs.
    """

    inputs: list[Any]
    states: list[Any]
    hidden: list[Any]
    starts: list[Any]
    hidden_starts: list[Any]
    parameters: dict[str, list[tuple[int, float | int]]]

    @property
    def hidden_start(self) -> list[float]:
        """The start values of the hidden states (0 where none is given)."""
        return [float(v.start) if v.start is not None else 0.0 for v in self.hidden]

    @property
    def initial(self) -> np.ndarray:
        """The initial state the FMU declares: the start values of the start parameters,
        or of the state variables."""
        return np.array([float(v.start) if v.start is not None else 0.0
                         for v in (self.starts or self.states)])


@dataclass(frozen=True)
class PlantNames:
    """The checked names of :func:`check_names`."""

    inputs: tuple[str, ...]
    states: tuple[str, ...]
    hidden: tuple[str, ...]
    starts: tuple[str, ...] | None
    hidden_starts: tuple[str, ...] | None

    def lookup(self, model: FMUModel, parameters: Mapping[str, Any]) -> PlantVariables:
        """The variables of ``model`` with these names, each of the kind its role needs.

        Raises
        ------
        InvalidParameterError
            A name that is not a variable of the FMU (the message lists them) or a
            variable of the wrong kind, a parameter value of the wrong type.
        """
        inputs = [model.lookup("input_names", s, "a Real variable with causality input",
                               lambda v: v.type in REAL_TYPES and v.causality == "input")
                  for s in self.inputs]
        states = _state_vars(model, "state_names", self.states, self.starts, "start=")
        hidden = _state_vars(model, "hidden_states", self.hidden, self.hidden_starts,
                             "hidden_start=")
        rule = "a Real parameter (causality parameter, variability fixed or tunable)"
        starts = [model.lookup("start_parameters", s, rule,
                               lambda v: is_parameter(v) and v.type in REAL_TYPES)
                  for s in self.starts or ()]
        hidden_starts = [model.lookup("hidden_start_parameters", s, rule,
                                      lambda v: is_parameter(v) and v.type in REAL_TYPES)
                         for s in self.hidden_starts or ()]
        by_type: dict[str, list[tuple[int, float | int]]] = {}
        for key, value in parameters.items():
            var = model.lookup("parameters", str(key), "a parameter (causality parameter, "
                               "variability fixed or tunable) of a numeric or Boolean type",
                               is_parameter)
            by_type.setdefault(var.type, []).append((var.valueReference, coerce(var, value)))
        return PlantVariables(inputs, states, hidden, starts, hidden_starts, by_type)


def _state_vars(model: FMUModel, option: str, names: tuple[str, ...],
                starts: tuple[str, ...] | None, key: str) -> list[Any]:
    if starts is not None:
        return [model.lookup(option, s, "a Real output or local variable",
                             is_readable_real) for s in names]
    keyword = "start_parameters" if option == "state_names" else "hidden_start_parameters"
    hint = (f"; if the FMU takes its initial state through parameters, name them with "
            f"{keyword} (plant spec key {key}PARAM,...)")
    return [model.lookup(option, s, "a Real variable with an exact or approx start value",
                         is_settable_state, hint) for s in names]


def check_names(n: int, m: int, *, input_names: str | Sequence[str],
                state_names: str | Sequence[str], hidden_states: str | Sequence[str],
                parameters: Mapping[str, Any], start_parameters: str | Sequence[str] | None,
                hidden_start_parameters: str | Sequence[str] | None,
                observe: Callable[..., Any] | None,
                actuate: Callable[..., Any] | None) -> PlantNames:
    """The variable names of an FMU plant with ``n`` states and ``m`` inputs, checked.

    The arguments are :class:`~lqrl.plants.fmu.FMUPlant`'s of the same names.

    Raises
    ------
    InvalidParameterError
        A name that is not a non-empty string, the wrong number of names for a
        role, a name used twice, a value given for a start parameter, or an
        ``observe``/``actuate`` that is not callable.
    """
    inputs, states = _names("input_names", input_names), _names("state_names", state_names)
    hidden = _names("hidden_states", hidden_states)
    for option, function in (("observe", observe), ("actuate", actuate)):
        if function is not None and not callable(function):
            raise fail(option, "a callable or None", function)
    if actuate is None and len(inputs) != m:
        raise fail("input_names", f"{m} names (one per input)", list(inputs))
    if (observe is None or start_parameters is None) and len(states) != n:
        raise fail("state_names", f"{n} names (one per state; with observe and "
                   "start_parameters any number of outputs)", list(states))
    starts = None if start_parameters is None else _names("start_parameters",
                                                         start_parameters)
    hidden_starts = None if hidden_start_parameters is None else _names(
        "hidden_start_parameters", hidden_start_parameters)
    if starts is not None and len(starts) != n:
        raise fail("start_parameters", f"{n} names (one per state)", list(starts))
    if hidden_starts is not None and len(hidden_starts) != len(hidden):
        raise fail("hidden_start_parameters",
                   f"{len(hidden)} names (one per hidden state)", list(hidden_starts))
    used = inputs + states + hidden + (starts or ()) + (hidden_starts or ())
    if len(set(used)) != len(used):
        raise fail("input_names, state_names, hidden_states, start parameters",
                   "distinct names", list(used))
    overlap = set(parameters) & set((starts or ()) + (hidden_starts or ()))
    if overlap:
        raise fail("parameters", "no value for a start parameter (reset sets those)",
                   sorted(overlap))
    return PlantNames(inputs, states, hidden, starts, hidden_starts)
