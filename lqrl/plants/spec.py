"""Plant specifications on the command line: ``linear`` or ``fmu:PATH[?OPTIONS]``.

A specification is a plain string, so a process pool can hand it to each worker,
which builds its own plant with :func:`make_plant` (an FMU plant extracts and
instantiates its FMU privately; nothing needs to be pickled).

``OPTIONS`` are ``name=value`` pairs joined by ``&``: ``inputs=``, ``states=``
and ``hidden=`` take comma-separated FMU variable names (the variable mapping of
:class:`~lqrl.plants.fmu.FMUPlant`; an empty ``hidden=`` means none); any other
name is an FMU parameter and its value the parameter's start value, e.g.
``fmu:dc_motor.fmu?use_inductance=true`` or
``fmu:plant.fmu?inputs=V&states=phi,omega&hidden=&J=3.3e-5``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from lqrl._validation import fail
from lqrl.errors import DependencyError
from lqrl.plants.base import Plant
from lqrl.problems.problem import Problem

__all__ = ["make_plant", "parse_fmu_spec", "resolve_spec"]

#: Options of an ``fmu:`` specification that map variables, and their keywords.
_MAPPING = {"inputs": "input_names", "states": "state_names", "hidden": "hidden_states"}
_FORM = "'linear' or 'fmu:PATH[?name=value&...]'"


def parse_fmu_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """Split ``"fmu:PATH?name=value&..."`` into the path and FMUPlant keywords.

    Returns
    -------
    path : str
    options : dict
        ``input_names`` / ``state_names`` / ``hidden_states`` tuples where given,
        and ``parameters`` (a dict of strings) if any parameter was given.
    """
    if not isinstance(spec, str) or not spec.startswith("fmu:"):
        raise fail("plant", _FORM, spec)
    path, _, query = spec[4:].partition("?")
    if not path:
        raise fail("plant", "an FMU path after 'fmu:'", spec)
    options: dict[str, Any] = {}
    parameters: dict[str, str] = {}
    for item in query.split("&") if query else []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise fail("plant", "FMU options of the form name=value joined by '&'", item)
        if key in options or key in parameters or _MAPPING.get(key) in options:
            raise fail("plant", "each FMU option at most once", key)
        if key in _MAPPING:
            options[_MAPPING[key]] = tuple(name for name in value.split(",") if name)
        else:
            parameters[key] = value
    if parameters:
        options["parameters"] = parameters
    return path, options


def resolve_spec(spec: str) -> str:
    """``spec`` with the FMU path made absolute (relative to the current folder).

    Use it before handing a specification to workers that may run in another
    folder; ``"linear"`` and the options are returned unchanged.
    """
    if spec == "linear":
        return spec
    path, _ = parse_fmu_spec(spec)
    query = spec[4 + len(path):]
    return f"fmu:{Path(path).expanduser().resolve()}{query}"


def make_plant(spec: str, problem: Problem) -> Plant:
    """Build the plant named by ``spec`` for ``problem``.

    ``"linear"`` is the problem's own linear model; ``"fmu:PATH[?OPTIONS]"`` a
    co-simulation FMU with the problem's sampling period and boxes (see
    :class:`~lqrl.plants.fmu.FMUPlant` and the module docstring for OPTIONS).
    The learner's δ_mon, discrete actions and score still come from
    ``problem``'s linear model.
    """
    if spec == "linear":
        return problem.plant()
    if isinstance(spec, str) and spec.startswith("fmu:"):
        path, options = parse_fmu_spec(spec)
        try:
            from lqrl.plants.fmu import FMUPlant
        except ImportError as exc:
            raise DependencyError(f"the FMU plant needs fmpy ({exc}); install it with "
                                  "'pip install fmpy'") from exc
        return FMUPlant.for_problem(path, problem, **options)
    raise fail("plant", _FORM, spec)
