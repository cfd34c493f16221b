"""What every export needs to know about a policy, in one plain record.

:func:`describe` turns any lqrl policy that declares its evaluation
(:meth:`lqrl.policies.Policy.pieces`, a
:class:`~lqrl.policies.pieces.PolicyPieces`) and an optional
:class:`~lqrl.problems.problem.Problem` into a :class:`PolicySpec`: the
features (normalized RBFs or a table) and their grid, the parameters, the
output (argmax or saturation), the bounds, the variable names and units, and
the provenance every generated file records (lqrl version, parameter hash,
problem name). The exporters branch on the pieces, never on the kind's name.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lqrl._validation import fail
from lqrl.policies.base import Policy, registered_kinds
from lqrl.policies.pieces import PolicyPieces

__all__ = ["PolicySpec", "describe", "policy_hash"]

_DEFAULT_LABEL = re.compile(r"^[xu]\[\d+\]$")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.]*$")


@dataclass(frozen=True)
class PolicySpec:
    """A policy as the exporters see it.

    Attributes
    ----------
    kind : str
        The policy's kind (:attr:`lqrl.policies.Policy.kind`), recorded in the files.
    features : {"rbf", "table"}
        Normalized RBFs on the grid, or multilinear interpolation of a table on
        its nodes (:mod:`lqrl.policies.pieces`).
    output : {"argmax", "saturate"}
        The action of the largest row, or the saturated rows plus ``gain · x``.
    centers : list of ndarray
        The 1-D RBF centres (a tabulated policy's grid nodes) per state dimension.
    widths : ndarray, shape (D,)
        The RBF widths (a tabulated policy's grid steps).
    params : ndarray, shape (P, N)
        ``θ`` (one row per discrete action), ``ϑ`` (one row per input) or the
        tabulated inputs (one row per input), flat grid index in C order.
    actions : ndarray, shape (n_actions, ninputs) or None
        The discrete actions of a greedy policy.
    input_low, input_high : ndarray, shape (ninputs,)
        Saturation bounds of a monotone policy; for a greedy one the problem's
        input box, else the range of its actions.
    state_low, state_high : ndarray, shape (D,)
        The problem's state box, else the RBF grid's bounds.
    state_names, input_names, state_units, input_units : tuple of str
    problem : str or None
        The problem's name, when a problem was given.
    dt : float or None
        The problem's sampling period.
    version : str
        The lqrl version that wrote the export.
    sha256 : str
        :func:`policy_hash` of the policy.
    gain : ndarray, shape (ninputs, D)
        The state feedback ``L`` added before saturation (zeros if the policy
        has none).
    periods : ndarray, shape (D,)
        The period of each periodic state dimension, 0 for the others.
    """

    kind: str
    centers: list[np.ndarray]
    widths: np.ndarray
    params: np.ndarray
    actions: np.ndarray | None
    input_low: np.ndarray
    input_high: np.ndarray
    state_low: np.ndarray
    state_high: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    state_units: tuple[str, ...]
    input_units: tuple[str, ...]
    problem: str | None
    dt: float | None
    version: str
    sha256: str
    gain: np.ndarray | None = None
    periods: np.ndarray | None = None
    features: str = "rbf"
    output: str = "saturate"

    def __post_init__(self) -> None:
        if self.gain is None:
            object.__setattr__(self, "gain", np.zeros((self.ninputs, self.nstates)))
        if self.periods is None:
            object.__setattr__(self, "periods", np.zeros(self.nstates))

    @property
    def nstates(self) -> int:
        """Number of states (RBF grid dimensions)."""
        return len(self.centers)

    @property
    def ninputs(self) -> int:
        """Number of inputs."""
        return int(self.input_low.size)

    @property
    def sizes(self) -> tuple[int, ...]:
        """RBF grid sizes."""
        return tuple(int(c.size) for c in self.centers)

    def provenance(self) -> list[str]:
        """Lines recording where the export comes from, for file headers."""
        what = "grid" if self.features == "table" else "RBF grid"
        units = ", ".join(f"{n} [{u or '-'}]" for n, u in zip(self.state_names,
                                                              self.state_units))
        iunits = ", ".join(f"{n} [{u or '-'}]" for n, u in zip(self.input_names,
                                                               self.input_units))
        return [
            f"lqrl version: {self.version}",
            f"policy kind: {self.kind}, {what} {' x '.join(map(str, self.sizes))}",
            f"policy sha256: {self.sha256}",
            f"problem: {self.problem or 'not given'}",
            f"states: {units}",
            f"inputs: {iunits}",
        ]


def _pieces(policy: Any) -> PolicyPieces:
    """The policy's :class:`PolicyPieces`, or an error naming what it is."""
    pieces = policy.pieces() if isinstance(policy, Policy) else None
    if pieces is None:
        raise fail("policy", "an lqrl policy that declares its evaluation (Policy.pieces: "
                   f"one of the kinds {sorted(registered_kinds())} or a subclass "
                   "returning its pieces)",
                   f"{type(policy).__name__} (kind {getattr(policy, 'kind', None)!r})")
    return pieces


def policy_hash(policy: Any) -> str:
    """The policy's identity: :meth:`lqrl.policies.Policy.parameter_hash` (SHA-256, hex).

    Parameters
    ----------
    policy : Policy
        An lqrl policy.

    Raises
    ------
    InvalidParameterError
        Not an lqrl policy.
    """
    _pieces(policy)
    return str(policy.parameter_hash())


def _names(option: str, given: Sequence[str] | None, labels: Sequence[str] | None,
           count: int, prefix: str) -> tuple[str, ...]:
    if given is None:
        if labels is not None and len(labels) == count and not any(
                _DEFAULT_LABEL.match(s) for s in labels):
            given = list(labels)
        else:
            given = [f"{prefix}{i + 1}" for i in range(count)]
    names = tuple(given)
    if len(names) != count or not all(isinstance(s, str) and _NAME.match(s) for s in names):
        raise fail(option, f"{count} variable names (letters, digits, '_' or '.', not "
                   "starting with a digit)", list(names))
    if len(set(names)) != count:
        raise fail(option, "distinct names", list(names))
    return names


def _units(option: str, given: Sequence[str] | None, known: Sequence[str] | None,
           count: int) -> tuple[str, ...]:
    units = tuple(given) if given is not None else tuple(known or ("",) * count)
    if len(units) != count or not all(isinstance(u, str) and '"' not in u and "*/" not in u
                                      for u in units):
        raise fail(option, f"{count} unit strings", list(units))
    return units


def describe(policy: Any, problem: Any = None, *, state_names: Sequence[str] | None = None,
             input_names: Sequence[str] | None = None, state_units: Sequence[str] | None = None,
             input_units: Sequence[str] | None = None) -> PolicySpec:
    """The :class:`PolicySpec` of ``policy``, with names, units and boxes from ``problem``.

    Names default to the problem's state and input labels (python-control's
    ``state_labels`` / ``input_labels``) unless these are python-control's
    defaults, else ``x1..xn`` and ``u1..um``. Units default to the problem's
    ``state_units`` and ``input_units``, else empty.

    ``problem`` is a :class:`~lqrl.problems.problem.Problem` or a
    :class:`~lqrl.problems.problem.ProblemRecord` (the problem a ``run.json``
    records).

    Parameters
    ----------
    policy : Policy
        An lqrl policy.
    problem : Problem or ProblemRecord, optional
        Names, units, boxes and ``dt``.
    state_names, input_names : sequence of str, optional
        Override the names.
    state_units, input_units : sequence of str, optional
        Override the units.

    Raises
    ------
    InvalidParameterError
        Not an lqrl policy, names or units of the wrong count, or a problem
        whose state or input dimension differs from the policy's.
    """
    from lqrl import __version__

    pieces = _pieces(policy)
    grid = pieces.grid
    params = np.asarray(pieces.params, dtype=float)
    actions = None if pieces.actions is None else np.asarray(pieces.actions, dtype=float)
    n = int(grid.ndim)
    if pieces.output != "argmax":
        ilo = np.asarray(pieces.input_low, dtype=float)
        ihi = np.asarray(pieces.input_high, dtype=float)
    elif problem is not None:
        ilo, ihi = np.asarray(problem.input_low), np.asarray(problem.input_high)
    else:
        assert actions is not None
        ilo, ihi = actions.min(axis=0), actions.max(axis=0)
    m = int(ilo.size)
    slabels = ilabels = sunits = iunits = None
    name = dt = None
    slo, shi = np.asarray(grid.low, dtype=float), np.asarray(grid.high, dtype=float)
    if problem is not None:
        if problem.nstates != n or problem.ninputs != m:
            raise fail("problem", f"a problem with {n} states and {m} inputs (the policy's)",
                       f"{problem.name!r} with {problem.nstates} states and "
                       f"{problem.ninputs} inputs")
        slabels = list(problem.state_names)
        ilabels = list(problem.input_names)
        sunits, iunits = problem.state_units, problem.input_units
        slo, shi = np.asarray(problem.state_low), np.asarray(problem.state_high)
        name, dt = str(problem.name), float(problem.dt)
    return PolicySpec(
        kind=str(policy.kind), features=pieces.features, output=pieces.output,
        centers=[np.asarray(c, dtype=float) for c in grid.centers_1d],
        widths=np.asarray(grid.widths, dtype=float), params=params, actions=actions,
        input_low=ilo.astype(float), input_high=ihi.astype(float),
        state_low=slo.astype(float), state_high=shi.astype(float),
        state_names=_names("state_names", state_names, slabels, n, "x"),
        input_names=_names("input_names", input_names, ilabels, m, "u"),
        state_units=_units("state_units", state_units, sunits, n),
        input_units=_units("input_units", input_units, iunits, m),
        problem=name, dt=dt, version=__version__, sha256=policy_hash(policy),
        gain=None if pieces.gain is None else np.asarray(pieces.gain, dtype=float),
        periods=np.asarray(getattr(grid, "periods", np.zeros(n)), dtype=float))
