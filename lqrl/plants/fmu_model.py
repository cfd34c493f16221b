"""What an FMU file offers, read from its ``modelDescription.xml`` without loading it.

:class:`FMUModel` validates the archive, picks the interface a plant will use
(FMI 2.0 co-simulation or model exchange, FMI 3.0 co-simulation), checks that
a binary for this platform is inside, and looks variables up by name with
errors that list what exists. :func:`describe_fmu` is the data behind
``lqrl fmu info``: versions, interfaces, variables and a suggested plant spec.
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import fmpy
import numpy as np
from fmpy.model_description import ModelDescription, ModelVariable

from lqrl._validation import fail
from lqrl.errors import InvalidParameterError

__all__ = ["INTERFACES", "FMUModel", "describe_fmu"]

#: Values of the ``interface`` option: ``auto`` prefers co-simulation.
INTERFACES: tuple[str, ...] = ("auto", "cs", "me")
#: Variable types that hold a real number (FMI 2.0 and FMI 3.0 names).
REAL_TYPES = ("Real", "Float64")
#: Parameter types a plant can set.
PARAMETER_TYPES = ("Real", "Float64", "Float32", "Integer", "Enumeration", "Int8", "UInt8",
                   "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64", "Boolean")
_SETTABLE_INITIAL = ("exact", "approx")


def path_error(expected: str, path: Path, why: str) -> InvalidParameterError:
    """An error about the ``path`` argument."""
    return InvalidParameterError(f"path: expected {expected}, got '{path}' ({why})")


def is_parameter(var: ModelVariable) -> bool:
    """A parameter whose start value can be set before initialisation."""
    return (var.causality == "parameter" and var.variability in ("fixed", "tunable")
            and var.type in PARAMETER_TYPES)


def is_settable_state(var: ModelVariable) -> bool:
    """A real variable whose start value (an initial state) can be set."""
    return (var.type in REAL_TYPES and var.initial in _SETTABLE_INITIAL
            and var.variability in ("continuous", "discrete")
            and var.causality in ("output", "local"))


def is_readable_real(var: ModelVariable) -> bool:
    """A real variable that can be read after a step (an output or a local)."""
    return var.type in REAL_TYPES and var.causality in ("output", "local")


def coerce(var: ModelVariable, value: Any) -> float | int:
    """``value`` as the number the FMU's type of ``var`` needs (strings allowed)."""
    try:
        if var.type == "Boolean":
            if isinstance(value, (bool, np.bool_)):
                return int(bool(value))
            text = str(value).strip().lower()
            if text not in ("true", "false", "1", "0"):
                raise ValueError(value)
            return int(text in ("true", "1"))
        if var.type not in ("Real", "Float64", "Float32"):
            number = float(value)
            if number != int(number):
                raise ValueError(value)
            return int(number)
        number = float(value)
        if not np.isfinite(number):
            raise ValueError(value)
        return number
    except (TypeError, ValueError, OverflowError):
        kind = ("a Boolean (true, false, 1 or 0)" if var.type == "Boolean" else
                "a finite real number" if var.type in ("Real", "Float64", "Float32")
                else "an integer")
        raise fail(f"parameters[{var.name!r}]", kind, value) from None


class FMUModel:
    """The model description of an FMU file and the interface a plant uses.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    interface : {"auto", "cs", "me"}
        ``"cs"``: co-simulation (FMI 2.0 or 3.0); ``"me"``: FMI 2.0 model
        exchange; ``"auto"``: co-simulation where the FMU offers it, else model
        exchange.

    Raises
    ------
    InvalidParameterError
        Missing file, not an FMU, an FMI version or interface lqrl cannot use,
        or no binary for this platform.
    """

    def __init__(self, path: str | Path, interface: str = "auto") -> None:
        if interface not in INTERFACES:
            raise fail("interface", f"one of {', '.join(INTERFACES)}", interface)
        p = Path(path).expanduser()
        if not p.is_file():
            raise path_error("an existing FMU file", p, "no such file")
        try:
            with zipfile.ZipFile(p) as zf:
                members = set(zf.namelist())
            md = fmpy.read_model_description(str(p), validate=True)
        except Exception as exc:  # zipfile, lxml and fmpy raise many kinds
            raise path_error("an FMU (a zip archive with a valid modelDescription.xml)", p,
                             f"{type(exc).__name__}: {exc}") from exc
        self.path = p.resolve()
        self.md: ModelDescription = md
        self.version: str = md.fmiVersion
        if self.version not in ("2.0", "3.0"):
            raise path_error("an FMI 2.0 or 3.0 FMU", p, f"FMI {md.fmiVersion}")
        offered = self.interfaces
        if interface == "auto":
            chosen = "cs" if "cs" in offered else "me" if "me" in offered else None
        else:
            chosen = interface if interface in offered else None
        if chosen is None:
            want = {"auto": "a co-simulation or model-exchange", "cs": "a co-simulation",
                    "me": "a model-exchange"}[interface]
            found = ", ".join(offered) or "no usable interface"
            extra = (" (FMI 3.0 model exchange is not supported)"
                     if self.version == "3.0" and md.modelExchange is not None else "")
            raise path_error(f"{want} FMU", p, f"FMI {self.version} with: {found}{extra}")
        self.interface: str = chosen
        kind = md.coSimulation if chosen == "cs" else md.modelExchange
        self.identifier: str = kind.modelIdentifier
        folder = fmpy.platform if self.version == "2.0" else fmpy.platform_tuple
        self.binary = f"binaries/{folder}/{self.identifier}{fmpy.sharedLibraryExtension}"
        if self.binary not in members:
            found_bin = sorted({m.split("/")[1] for m in members
                                if m.startswith("binaries/") and m.count("/") >= 2}) or ["none"]
            raise path_error(f"an FMU with a binary for {folder} ({self.binary})", p,
                             f"binaries for {', '.join(found_bin)}; build one with "
                             "'lqrl fmu build'")
        self.variables: dict[str, ModelVariable] = {v.name: v for v in md.modelVariables}

    @property
    def interfaces(self) -> tuple[str, ...]:
        """The interfaces lqrl can use: ``"cs"`` and/or ``"me"``."""
        offered = []
        if self.md.coSimulation is not None:
            offered.append("cs")
        if self.md.modelExchange is not None and self.version == "2.0":
            offered.append("me")
        return tuple(offered)

    def lookup(self, option: str, name: str, rule: str,
               ok: Callable[[ModelVariable], bool], hint: str = "") -> ModelVariable:
        """The variable ``name``; an unknown name or a broken ``rule`` raises."""
        var = self.variables.get(name)
        if var is None:
            raise InvalidParameterError(
                f"{option}: expected names of variables of the FMU {self.identifier!r}, got "
                f"{name!r}; its variables are: {', '.join(self.variables)}")
        if not ok(var):
            raise InvalidParameterError(
                f"{option}: expected {rule}, got {name!r} (type {var.type}, causality "
                f"{var.causality}, variability {var.variability}, initial {var.initial})"
                f"{hint}")
        return var

    def state_index(self) -> dict[str, int]:
        """Model exchange: the index in the continuous-state vector of each state."""
        index = {}
        for i, unknown in enumerate(self.md.derivatives):
            state = getattr(unknown.variable, "derivative", None)
            if state is not None:
                index[state.name] = i
        return index


def _start(var: ModelVariable) -> Any:
    start = var.start
    if isinstance(start, str) and var.type in REAL_TYPES:
        try:
            return float(start)
        except ValueError:
            return start
    return start


def _variable(var: ModelVariable) -> dict[str, Any]:
    return {"name": var.name, "type": var.type, "causality": var.causality,
            "variability": var.variability, "initial": var.initial, "start": _start(var),
            "unit": getattr(var, "unit", None) or getattr(getattr(var, "declaredType", None),
                                                          "unit", None),
            "description": var.description}


def _start_parameter(name: str, params: set[str]) -> str:
    """The parameter that likely sets the initial value of ``name``, or a placeholder."""
    candidates = (f"{name}0", f"{name}_0", f"{name}_start", f"{name}Start", f"{name}_init",
                  f"{name}_initial", f"{name}0_")
    return next((c for c in candidates if c in params), f"<parameter for {name}>")


def _suggest(path: Path, variables: list[ModelVariable], nstates: int | None) -> str | None:
    """A plant spec for the FMU where its variables suggest one, else None.

    The real inputs are the inputs; the first ``nstates`` real outputs (all if
    None) the states, the other outputs hidden states; outputs whose start
    value cannot be set get start parameters named like ``theta0``.
    """
    inputs = [v.name for v in variables if v.causality == "input" and v.type in REAL_TYPES]
    outputs = [v for v in variables if v.causality == "output" and v.type in REAL_TYPES]
    if not inputs or not outputs or (nstates is not None and len(outputs) < nstates):
        return None
    states, hidden = outputs[:nstates], outputs[len(outputs) if nstates is None else nstates:]
    params = {v.name for v in variables if is_parameter(v) and v.type in REAL_TYPES}
    query = [f"inputs={','.join(inputs)}", f"states={','.join(v.name for v in states)}",
             f"hidden={','.join(v.name for v in hidden)}"]
    if not all(is_settable_state(v) for v in states):
        query.append("start=" + ",".join(_start_parameter(v.name, params) for v in states))
    if hidden and not all(is_settable_state(v) for v in hidden):
        query.append("hidden_start=" + ",".join(_start_parameter(v.name, params)
                                                for v in hidden))
    return f"fmu:{path}?" + "&".join(query)


def describe_fmu(path: str | Path, nstates: int | None = None) -> dict[str, Any]:
    """What ``lqrl fmu info`` prints: FMI version, interfaces, variables, a plant spec.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    nstates : int, optional
        States of the learner's problem: the suggested spec maps the first
        ``nstates`` outputs to ``states=`` and the others to ``hidden=``
        (default: every output is a state).

    Returns
    -------
    dict
        ``path``, ``fmi_version``, ``model_name``, ``generation_tool``,
        ``interfaces`` (``"cs"``/``"me"`` with model identifiers),
        ``binary_for_this_platform``, ``inputs``, ``outputs``, ``parameters``,
        ``continuous_states`` (each variable a dict of name, type, causality,
        variability, initial, start, unit, description), ``event_indicators``
        (their number: model exchange with events needs CVode) and ``suggested_spec``
        (None where no guess is possible; ``<parameter for NAME>`` marks a start
        parameter that could not be guessed).
    """
    p = Path(path).expanduser()
    if not p.is_file():
        raise path_error("an existing FMU file", p, "no such file")
    try:
        md = fmpy.read_model_description(str(p), validate=True)
        with zipfile.ZipFile(p) as zf:
            members = set(zf.namelist())
    except Exception as exc:
        raise path_error("an FMU (a zip archive with a valid modelDescription.xml)", p,
                         f"{type(exc).__name__}: {exc}") from exc
    folder = fmpy.platform if md.fmiVersion == "2.0" else fmpy.platform_tuple
    interfaces = {}
    for key, kind in (("cs", md.coSimulation), ("me", md.modelExchange)):
        if kind is not None:
            binary = f"binaries/{folder}/{kind.modelIdentifier}{fmpy.sharedLibraryExtension}"
            interfaces[key] = {"model_identifier": kind.modelIdentifier,
                               "binary": binary in members}
    variables = list(md.modelVariables)
    states = [getattr(u.variable, "derivative", None) for u in md.derivatives]
    return {
        "path": str(p.resolve()),
        "fmi_version": md.fmiVersion,
        "model_name": md.modelName,
        "generation_tool": md.generationTool,
        "interfaces": interfaces,
        "platform": folder,
        "inputs": [_variable(v) for v in variables if v.causality == "input"],
        "outputs": [_variable(v) for v in variables if v.causality == "output"],
        "parameters": [_variable(v) for v in variables if v.causality == "parameter"],
        "continuous_states": [s.name for s in states if s is not None],
        "event_indicators": int(md.numberOfEventIndicators or 0),
        "suggested_spec": _suggest(p.resolve(), variables, nstates),
    }
