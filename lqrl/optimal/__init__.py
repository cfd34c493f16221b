"""The optimal-control reference for small problems: value iteration on a grid.

:func:`optimal` solves a problem of up to 3 states (4 where the table fits in
memory) on its model, its nonlinear plant or any plant, and returns an
:class:`OptimalResult`: the value on the grid, the greedy policy as an lqrl
:class:`~lqrl.policies.TabulatedPolicy` (score, save, export it like a learned
one) and an :class:`OptimalReport` of the DP score beside ``u ≡ 0`` and the
saturated LQR, i.e. the headroom a learner has on that plant.

Modules: :mod:`~lqrl.optimal.grid` (nodes and multilinear interpolation),
:mod:`~lqrl.optimal.transitions` (the table of every node and level),
:mod:`~lqrl.optimal.value_iteration` (and its compiled sweeps,
:mod:`~lqrl.optimal.kernels`), :mod:`~lqrl.optimal.policy` (the greedy
policies), :mod:`~lqrl.optimal.result` (result and report),
:mod:`~lqrl.optimal.solve` (the entry point).

The package is callable: ``lqrl.optimal(problem, ...)`` is
``lqrl.optimal.optimal(problem, ...)``.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

from lqrl.optimal.grid import StateGrid

if TYPE_CHECKING:  # pragma: no cover
    from lqrl.optimal.policy import LookAheadPolicy
    from lqrl.optimal.result import OptimalReport, OptimalResult
    from lqrl.optimal.solve import input_levels, optimal

__all__ = ["LookAheadPolicy", "OptimalReport", "OptimalResult", "StateGrid", "input_levels",
           "optimal"]

#: Names resolved on first use (lqrl.policies imports the grid from here, and the
#: solver imports lqrl.policies).
_HOMES = {"LookAheadPolicy": "lqrl.optimal.policy", "OptimalReport": "lqrl.optimal.result",
          "OptimalResult": "lqrl.optimal.result", "input_levels": "lqrl.optimal.solve",
          "optimal": "lqrl.optimal.solve", "__wrapped__": "lqrl.optimal.solve"}


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'lqrl.optimal' has no attribute {name!r}")
    return getattr(importlib.import_module(home), "optimal" if name == "__wrapped__" else name)


class _CallablePackage(types.ModuleType):
    """The package, callable as :func:`~lqrl.optimal.solve.optimal`."""

    def __call__(self, *args: Any, **kwargs: Any) -> OptimalResult:
        from lqrl.optimal.solve import optimal

        return optimal(*args, **kwargs)


sys.modules[__name__].__class__ = _CallablePackage
