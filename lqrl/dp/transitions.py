"""The transition table of a grid: every (node, input level) pair stepped once.

For each node ``x_s`` of a :class:`~lqrl.policies.grid.StateGrid` and each
joint input level ``u_l``, the next state ``x' = f(x_s, u_l)`` is computed
once, on the dynamics the solver is asked to use, and stored as the ``2^D``
node indices and weights of its multilinear interpolation, beside the reward
``ρ(x_s, u_l)``. A Bellman backup is then a weighted sum over stored indices.

Sources of ``f``, fastest first:

* the problem's model ``x' = A x + B u`` (periodic states wrapped, the others
  saturated, as the problem's plant does), or a plant declaring linear
  dynamics (:class:`~lqrl.plants.capabilities.SupportsCompiledSteps`);
* a plant that makes the step after a reset for many pairs
  (:class:`~lqrl.plants.capabilities.SupportsTransitionTable`, e.g. every
  :class:`~lqrl.plants.FMUPlant`): one call per chunk of nodes, all levels;
* a plant that batch-steps (:class:`~lqrl.plants.capabilities.SupportsBatchSteps`,
  e.g. :class:`~lqrl.plants.NonlinearPlant`): one call per level on all nodes;
* any other plant: ``reset(x_s)`` then ``step(u_l)`` for every pair, one at a
  time.

Each is advanced through a progress bar.

The table takes ``N L 2^D (4 + 8) + 8 N L`` bytes (int32 indices, float64
weights and rewards; int64 indices above 2^31 nodes): :func:`table_bytes`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from lqrl.errors import PlantError
from lqrl.plants.capabilities import (
    SupportsBatchSteps,
    SupportsCompiledSteps,
    SupportsTransitionTable,
)
from lqrl.policies.grid import StateGrid
from lqrl.problems.problem import Problem

__all__ = ["Dynamics", "Transitions", "build_transitions", "dynamics_of", "table_bytes"]

#: Rows per batch-step call (bounds the transient memory of a batch).
_CHUNK = 262_144
#: Most nodes per transition-table call (a progress update at least this often).
_TABLE_ROWS = 1024
#: Seconds the rest of a transition table would still take in this process above
#: which it goes to worker processes (where ``workers > 1``): starting them costs a
#: few seconds each.
_POOL_AFTER_S = 20.0


def _cpu() -> float:
    """CPU seconds of this process, its finished child processes and its pool workers."""
    from lqrl.evaluation.pool import worker_cpu_seconds

    try:
        import resource
    except ImportError:  # pragma: no cover - not POSIX
        return time.process_time() + worker_cpu_seconds()
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + kids.ru_utime + kids.ru_stime + worker_cpu_seconds()


def table_bytes(n_nodes: int, n_levels: int, ndim: int) -> int:
    """Bytes of the transition table of ``n_nodes`` nodes and ``n_levels`` levels."""
    index_bytes = 4 if n_nodes < 2**31 else 8
    return int(n_nodes) * int(n_levels) * ((1 << ndim) * (index_bytes + 8) + 8)


@dataclass(frozen=True)
class Dynamics:
    """Where the next states come from.

    Attributes
    ----------
    describe : str
        E.g. ``"the problem's linear model"`` or ``"NonlinearPlant (batch steps)"``.
    batch : callable or None
        ``batch(x (M, n), u (M, m)) -> x' (M, n)``, or None for a plant that does
        not batch-step (the one-step look-ahead policy needs it).
    plant : Plant or None
        The plant, stepped one state at a time where neither ``table`` nor
        ``batch`` is given.
    table : callable or None
        ``table(x (M, n), levels (L, m)) -> x' (M, L, n)``, the step after a reset
        for every pair; used before ``batch`` where both are given.
    """

    describe: str
    batch: Callable[[np.ndarray, np.ndarray], np.ndarray] | None
    plant: Any = None
    table: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None


def dynamics_of(problem: Problem, plant: Any, levels: np.ndarray) -> Dynamics:
    """The :class:`Dynamics` of ``plant`` (None: the problem's model) for the input ``levels``."""
    if plant is None:
        A, B = problem.A, problem.B
        return Dynamics("the problem's linear model",
                        lambda x, u: problem.constrain_state(x @ A.T + u @ B.T))
    name = type(plant).__name__
    if isinstance(plant, SupportsCompiledSteps):
        lin = plant.compiled_dynamics(levels)
        if lin is not None and np.shape(lin.A) == (problem.nstates,) * 2:
            A, B = np.asarray(lin.A), np.asarray(lin.B)
            lo, hi = np.asarray(lin.state_low), np.asarray(lin.state_high)
            return Dynamics(f"{name} (linear dynamics)",
                            lambda x, u: np.clip(x @ A.T + u @ B.T, lo, hi))
    batch = (lambda x, u: plant.batch_step(x, u, 0.0)) if isinstance(
        plant, SupportsBatchSteps) else None
    if isinstance(plant, SupportsTransitionTable):
        how = getattr(plant, "transition_table_source", "transition table")
        return Dynamics(f"{name} ({how})", batch, plant, plant.transition_table)
    if batch is not None:
        return Dynamics(f"{name} (batch steps)", batch, plant)
    return Dynamics(f"{name} (one state at a time)", None, plant)


@dataclass(frozen=True)
class Transitions:
    """The table of one grid and one set of input levels.

    Attributes
    ----------
    grid : StateGrid
    levels : ndarray, shape (L, m)
        The joint input levels.
    index : ndarray of int32 (or int64), shape (N, L, 2^D)
        Interpolation nodes of each next state.
    weight : ndarray, shape (N, L, 2^D)
        Their weights (summing to 1 per pair).
    reward : ndarray, shape (N, L)
        ``ρ(x_s, u_l)``.
    source : str
        What computed the next states.
    seconds : float
        CPU time spent computing the table (worker processes included).
    """

    grid: StateGrid
    levels: np.ndarray
    index: np.ndarray
    weight: np.ndarray
    reward: np.ndarray
    source: str
    seconds: float

    @property
    def nbytes(self) -> int:
        """Memory of the table."""
        return int(self.index.nbytes + self.weight.nbytes + self.reward.nbytes)


def _one_at_a_time(plant: Any, nodes: np.ndarray, u: np.ndarray, bar: Any) -> np.ndarray:
    out = np.empty_like(nodes)
    for s, x in enumerate(nodes):
        plant.reset(x)
        out[s] = np.asarray(plant.step(u), dtype=float)
        if bar is not None:
            bar.update(1)
    return out


def build_transitions(problem: Problem, grid: StateGrid, levels: np.ndarray,
                      dynamics: Dynamics, bar: Any = None, workers: int = 1) -> Transitions:
    """Step every (node, level) pair once and store the interpolation of the next states.

    Parameters
    ----------
    problem : Problem
        Gives the reward.
    grid : StateGrid
    levels : ndarray, shape (L, m)
    dynamics : Dynamics
        From :func:`dynamics_of`.
    bar : tqdm or None
        Advanced by one per transition.
    workers : int
        Processes that may make the pairs of a transition table
        (``dynamics.table``) whose rest would take more than about 20 s here,
        each with its own instance of the plant built from its ``factory()``
        (:mod:`lqrl.evaluation.pool`); the same numbers as in this process.

    Raises
    ------
    PlantError
        If a next state is not finite (the message names the node and the level).
    """
    start = _cpu()
    nodes = grid.nodes()
    n_nodes, n_levels, k = grid.size, levels.shape[0], grid.n_corners
    itype = np.int32 if n_nodes < 2**31 else np.int64
    index = np.empty((n_nodes, n_levels, k), dtype=itype)
    weight = np.empty((n_nodes, n_levels, k))
    reward = np.empty((n_nodes, n_levels))

    def store(level: int, lo: int, x: np.ndarray, nxt: np.ndarray) -> None:
        u = levels[level]
        if nxt.shape != x.shape or not np.all(np.isfinite(nxt)):
            bad = int(np.argmax(~np.isfinite(nxt).all(axis=1))) if nxt.shape == x.shape \
                else 0
            raise PlantError(f"transitions: the next state of node {x[bad].tolist()} under "
                             f"input {u.tolist()} from {dynamics.describe} is "
                             f"{nxt[bad].tolist() if nxt.shape == x.shape else nxt.shape}, "
                             "expected a finite state")
        idx, w = grid.weights(nxt)
        index[lo:lo + x.shape[0], level] = idx
        weight[lo:lo + x.shape[0], level] = w
        reward[lo:lo + x.shape[0], level] = problem.reward(x, np.broadcast_to(
            u, (x.shape[0], u.size)))

    if dynamics.table is not None:
        rows = max(1, min(_TABLE_ROWS, _CHUNK // max(n_levels, 1)))

        def put(lo: int, nxt: np.ndarray) -> None:
            x = nodes[lo:lo + rows]
            if nxt.shape != (x.shape[0], n_levels, x.shape[1]):
                raise PlantError(f"transitions: {dynamics.describe} gave next states of "
                                 f"shape {nxt.shape}, expected {(x.shape[0], n_levels)} "
                                 f"+ {(x.shape[1],)}")
            for level in range(n_levels):
                store(level, lo, x, nxt[:, level])
            if bar is not None:
                bar.update(x.shape[0] * n_levels)

        lo = 0
        while lo < n_nodes:
            t0 = time.perf_counter()
            x = nodes[lo:lo + rows]
            put(lo, np.asarray(dynamics.table(x, levels), dtype=float))
            lo += x.shape[0]
            left = (time.perf_counter() - t0) / x.shape[0] * (n_nodes - lo)
            if workers > 1 and lo < n_nodes and left > _POOL_AFTER_S:
                from lqrl.evaluation.pool import plant_recipe, pooled_transitions

                recipe = plant_recipe(problem, dynamics.plant)
                if recipe is not None:
                    pooled_transitions(problem, recipe, nodes[lo:], levels, workers, rows,
                                       lambda at, nxt, first=lo: put(first + at, nxt),
                                       dynamics.plant)
                    break
    else:
        for level, u in enumerate(levels):
            for lo in range(0, n_nodes, _CHUNK):
                x = nodes[lo:lo + _CHUNK]
                if dynamics.batch is not None:
                    nxt = np.asarray(dynamics.batch(x, np.broadcast_to(
                        u, (x.shape[0], u.size))), dtype=float)
                else:
                    nxt = _one_at_a_time(dynamics.plant, x, u, bar)
                store(level, lo, x, nxt)
                if bar is not None and dynamics.batch is not None:
                    bar.update(x.shape[0])
    return Transitions(grid, levels, index, weight, reward, dynamics.describe,
                       _cpu() - start)
