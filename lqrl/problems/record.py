"""A problem as a run's files record it: :class:`ProblemRecord` (no model, no
dependency beyond NumPy), and the check of unit strings shared with
:class:`~lqrl.problems.problem.Problem`."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from lqrl._validation import fail

__all__ = ["ProblemRecord", "check_units"]


def check_units(name: str, units: Any, count: int) -> tuple[str, ...]:
    """``units`` as a tuple of ``count`` unit strings (None: ``count`` empty strings)."""
    if units is None:
        return ("",) * count
    if isinstance(units, str):
        raise fail(name, f"a sequence of {count} unit strings", units)
    try:
        out = tuple(units)
    except TypeError:
        raise fail(name, f"a sequence of {count} unit strings", units) from None
    if len(out) != count or not all(isinstance(u, str) and '"' not in u and "*/" not in u
                                    for u in out):
        raise fail(name, f"{count} unit strings (without '\"' or '*/')", list(out))
    return out


@dataclass(frozen=True)
class ProblemRecord:
    """A problem as a run's files record it: its name, sampling period, boxes, and the
    names and units of its states and inputs.

    It is what an export needs of a problem (a :class:`Problem` has the same
    attributes), so a policy learned on any problem, registered or not, is
    exported with its own box, names and units from the run's ``run.json``.

    Attributes
    ----------
    name : str
    dt : float
        Sampling period (s).
    state_low, state_high : tuple of float
    input_low, input_high : tuple of float
    state_names, input_names : tuple of str
    state_units, input_units : tuple of str
    """

    name: str
    dt: float
    state_low: tuple[float, ...]
    state_high: tuple[float, ...]
    input_low: tuple[float, ...]
    input_high: tuple[float, ...]
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    state_units: tuple[str, ...]
    input_units: tuple[str, ...]

    @property
    def nstates(self) -> int:
        """Number of states."""
        return len(self.state_low)

    @property
    def ninputs(self) -> int:
        """Number of inputs."""
        return len(self.input_low)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (lists for the tuples)."""
        return {f.name: (list(v) if isinstance(v, tuple) else v)
                for f in fields(self) for v in [getattr(self, f.name)]}

    @classmethod
    def from_dict(cls, data: Any) -> ProblemRecord:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        data : mapping
            What :meth:`to_dict` returned (e.g. ``run.json``'s ``problem``).

        Raises
        ------
        InvalidParameterError
            A key missing, or a value of the wrong type or length.
        """
        if not isinstance(data, Mapping):
            raise fail("problem", "a problem record (a JSON object)", data)
        missing = sorted({f.name for f in fields(cls)} - set(data))
        if missing:
            raise fail("problem", f"a problem record with the keys {missing}", sorted(data))
        try:
            n, m = len(data["state_low"]), len(data["input_low"])
            floats = {k: tuple(float(v) for v in data[k]) for k in
                      ("state_low", "state_high", "input_low", "input_high")}
            texts = {k: tuple(str(v) for v in data[k]) for k in
                     ("state_names", "input_names", "state_units", "input_units")}
            record = cls(name=str(data["name"]), dt=float(data["dt"]), **floats, **texts)
        except (TypeError, ValueError) as exc:
            raise fail("problem", "a problem record of numbers and strings", data) from exc
        sizes = {"state_high": n, "state_names": n, "state_units": n, "input_high": m,
                 "input_names": m, "input_units": m}
        for key, size in sizes.items():
            if len(getattr(record, key)) != size:
                raise fail(f"problem.{key}", f"{size} entries", list(getattr(record, key)))
        return record
