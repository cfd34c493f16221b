"""The optimal-control reference for small problems: value iteration on a grid.

:func:`~lqrl.dp.solve.optimal` (``lqrl.optimal`` at the top level) solves a
problem of up to 3 states (4 where the table fits in memory) on its model, its
nonlinear plant or any plant, and returns an :class:`OptimalResult`: the value
on the grid, the greedy policy as an lqrl
:class:`~lqrl.policies.TabulatedPolicy` (score, save, export it like a learned
one) and an :class:`OptimalReport` of the DP score beside ``u ≡ 0`` and the
saturated LQR, i.e. the headroom a learner has on that plant.

Modules: :mod:`~lqrl.dp.transitions` (the table of every grid node and input
level, on the nodes and interpolation of :mod:`lqrl.policies.grid`),
:mod:`~lqrl.dp.value_iteration` (and its compiled sweeps,
:mod:`~lqrl.dp.kernels`), :mod:`~lqrl.dp.policy` (the greedy policies),
:mod:`~lqrl.dp.result` (result and report), :mod:`~lqrl.dp.solve` (the entry
point), :mod:`~lqrl.dp.figure` (heat maps).
"""

from __future__ import annotations

from lqrl.dp.policy import LookAheadPolicy
from lqrl.dp.result import OptimalReport, OptimalResult
from lqrl.dp.solve import input_levels, optimal
from lqrl.policies.grid import StateGrid

__all__ = ["LookAheadPolicy", "OptimalReport", "OptimalResult", "StateGrid", "input_levels",
           "optimal"]
