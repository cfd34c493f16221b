"""Plant specifications on the command line: ``problem``, ``linear`` or ``fmu:PATH[?OPTIONS]``.

- ``problem``: the problem's own plant (:meth:`~lqrl.problems.problem.Problem.plant`:
  its ``plant_factory``'s, e.g. the nonlinear pendulum, else its linear model); the
  default of ``lqrl train``, ``lqrl reproduce`` and ``lqrl cosim``;
- ``linear``: the problem's linear model ``x' = A x + B u``
  (:meth:`~lqrl.problems.problem.Problem.model_plant`), also for a problem whose own
  plant is nonlinear; for a problem without ``plant_factory`` the two are the same plant;
- ``fmu:PATH[?OPTIONS]``: a co-simulation or model-exchange FMU.

A specification is a plain string, so a process pool can hand it to each worker,
which builds its own plant with :func:`make_plant` (an FMU plant extracts and
instantiates its FMU privately; nothing needs to be pickled).

``OPTIONS`` are ``key=value`` pairs joined by ``&`` (the grammar, with
examples, is in ``docs/fmu.md``, "Plant specs"):

- ``inputs=``, ``states=``, ``hidden=``: comma-separated FMU variable names
  (the variable mapping of :class:`~lqrl.plants.fmu.FMUPlant`; an empty
  ``hidden=`` means none);
- ``start=``, ``hidden_start=``: parameters that set the initial state (one
  per state / hidden state);
- ``interface=``: ``auto`` (default), ``cs`` or ``me``;
- ``tolerance=``: CVode's relative tolerance for model exchange;
- ``integrator=``: ``cvode`` (default) or ``dopri5`` for model exchange;
- any other key is an FMU parameter and its value the parameter's start
  value, e.g. ``fmu:dc_motor.fmu?use_inductance=true`` or
  ``fmu:motor.fmu?inputs=voltage&states=theta,omega&hidden=&start=theta0,omega0&tau_c=0.005``.
  A key that is neither names the keys that exist.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from lqrl._validation import fail
from lqrl.errors import DependencyError, InvalidParameterError
from lqrl.plants.base import Plant
from lqrl.problems.problem import Problem

__all__ = ["OWN_SPECS", "SPEC_KEYS", "make_plant", "other_plant", "parse_fmu_spec",
           "resolve_spec", "same_plant"]

#: Options of an ``fmu:`` specification that take lists of names, and their keywords.
_MAPPING = {"inputs": "input_names", "states": "state_names", "hidden": "hidden_states",
            "start": "start_parameters", "hidden_start": "hidden_start_parameters"}
#: Options that take one value.
_SCALARS = {"interface": "interface", "tolerance": "tolerance", "integrator": "integrator"}
#: Every key of an ``fmu:`` specification that is not an FMU parameter.
SPEC_KEYS: tuple[str, ...] = (*_MAPPING, *_SCALARS)
_FORM = "'problem', 'linear' or 'fmu:PATH[?key=value&...]'"

#: The specs built from the problem itself (no file): its own plant and its linear model.
OWN_SPECS: tuple[str, ...] = ("problem", "linear")


def parse_fmu_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """Split ``"fmu:PATH?name=value&..."`` into the path and FMUPlant keywords.

    Returns
    -------
    path : str
    options : dict
        ``input_names`` / ``state_names`` / ``hidden_states`` /
        ``start_parameters`` / ``hidden_start_parameters`` tuples,
        ``interface`` and ``integrator`` (str) and ``tolerance`` (float) where given, and
        ``parameters`` (a dict of strings) if any other key was given.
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
        keyword = _MAPPING.get(key) or _SCALARS.get(key)
        if key in parameters or keyword in options:
            raise fail("plant", "each FMU option at most once", key)
        if key in _MAPPING:
            options[keyword] = tuple(name for name in value.split(",") if name)
        elif key == "tolerance":
            try:
                options[keyword] = float(value)
            except ValueError:
                raise fail("plant", "tolerance=NUMBER (CVode's relative tolerance)",
                           item) from None
        elif key in ("interface", "integrator"):
            options[keyword] = value
        else:
            parameters[key] = value
    if parameters:
        options["parameters"] = parameters
    return path, options


def resolve_spec(spec: str) -> str:
    """``spec`` with the FMU path made absolute (relative to the current folder).

    Use it before handing a specification to workers that may run in another
    folder; ``"problem"``, ``"linear"`` and the options are returned unchanged.
    """
    if spec in OWN_SPECS:
        return spec
    path, _ = parse_fmu_spec(spec)
    query = spec[4 + len(path):]
    return f"fmu:{Path(path).expanduser().resolve()}{query}"


def same_plant(a: str, b: str, problem: Problem) -> bool:
    """True if the specs ``a`` and ``b`` name the same plant of ``problem`` (equal specs,
    or ``"problem"`` and ``"linear"`` of a problem whose own plant is its linear model)."""
    if a == b:
        return True
    return {a, b} == set(OWN_SPECS) and problem.plant_factory is None


def other_plant(spec: str, problem: Problem) -> Plant | None:
    """The plant of ``spec`` if it is another system than ``problem``'s own, else None.

    ``"problem"`` names the problem's own plant, which a learner makes (and
    closes) itself and which is scored as the model (so does ``"linear"`` for a
    problem whose own plant is its linear model); any other spec is opened here,
    for the caller to pass on and close.
    """
    return None if same_plant(spec, "problem", problem) else make_plant(spec, problem)


def make_plant(spec: str, problem: Problem) -> Plant:
    """Build the plant named by ``spec`` for ``problem``.

    ``"problem"`` is the problem's own plant (:meth:`Problem.plant
    <lqrl.problems.problem.Problem.plant>`), ``"linear"`` its linear model
    (:meth:`Problem.model_plant <lqrl.problems.problem.Problem.model_plant>`),
    ``"fmu:PATH[?OPTIONS]"`` a co-simulation FMU with the problem's sampling
    period and boxes (see :class:`~lqrl.plants.fmu.FMUPlant` and the module
    docstring for OPTIONS). The learner's δ_mon, discrete actions and score
    still come from ``problem``'s linear model.
    """
    if spec == "problem":
        return problem.plant()
    if spec == "linear":
        return problem.model_plant()
    if isinstance(spec, str) and spec.startswith("fmu:"):
        path, options = parse_fmu_spec(spec)
        try:
            from lqrl.plants.fmu import FMUPlant
        except ImportError as exc:
            raise DependencyError(f"the FMU plant needs fmpy ({exc}); install it with "
                                  "'pip install fmpy'") from exc
        _check_parameter_keys(spec, path, options)
        return FMUPlant.for_problem(path, problem, **options)
    raise fail("plant", _FORM, spec)


def _check_parameter_keys(spec: str, path: str, options: dict[str, Any]) -> None:
    """Refuse a key that is neither an option nor a parameter of the FMU, naming both."""
    parameters = options.get("parameters") or {}
    if not parameters:
        return
    from lqrl.plants.fmu_model import FMUModel, is_parameter

    model = FMUModel(path, options.get("interface", "auto"))
    known = [v.name for v in model.md.modelVariables if is_parameter(v)]
    unknown = [key for key in parameters if key not in known]
    if unknown:
        raise InvalidParameterError(
            f"plant: expected keys of an fmu: spec ({', '.join(SPEC_KEYS)}) or parameters of "
            f"the FMU {model.identifier!r} ({', '.join(known) or 'none'}), got "
            f"{', '.join(repr(k) for k in unknown)} in {spec!r}")
