"""``lqrl.optimal``: the optimal-control reference of a small problem, by value iteration.

Checks the request, prints its cost, builds the transition table
(:mod:`lqrl.dp.transitions`), iterates (:mod:`lqrl.dp.value_iteration`),
forms the greedy policies (:mod:`lqrl.dp.policy`) and scores them beside
``u ≡ 0`` and the saturated LQR, with the same solve on a grid of half the
resolution as a convergence check (:class:`~lqrl.dp.result.OptimalReport`).
"""

from __future__ import annotations

import dataclasses
import logging
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from lqrl._validation import check_int, check_positive, fail
from lqrl.dp.policy import LookAheadPolicy, tabulated_policy
from lqrl.dp.result import OptimalReport, OptimalResult, headroom
from lqrl.dp.transitions import Dynamics, build_transitions, dynamics_of, table_bytes
from lqrl.dp.value_iteration import value_iteration
from lqrl.errors import InvalidParameterError
from lqrl.learning.run_size import available_memory
from lqrl.policies.grid import StateGrid
from lqrl.problems.problem import Problem, grid_states

__all__ = ["DEFAULT_GRID", "MAX_STATES", "input_levels", "optimal"]

_log = logging.getLogger("lqrl.dp")

#: Default nodes per state, by the number of states.
DEFAULT_GRID: dict[int, int] = {1: 1001, 2: 301, 3: 51, 4: 15}
#: The most states a grid DP is attempted on.
MAX_STATES: int = 4
#: Rough CPU seconds per table entry (node x level x corner) of a whole solve, measured on
#: a 2-core machine; only for the printed estimate.
_SECONDS_PER_ENTRY = 1.5e-7


def _gib(n: float) -> str:
    return f"{n / 2**30:.2f} GiB" if n >= 2**28 else f"{n / 2**20:.1f} MiB"


def input_levels(problem: Problem, levels: Any = 41, actions: Any = None) -> np.ndarray:
    """The joint input levels (L, m) of a DP.

    Parameters
    ----------
    problem : Problem
    levels : int or sequence
        An int: that many equidistant levels over each input's box; a sequence
        of one entry per input, each an int (equidistant levels) or a 1-D array
        of levels. The joint levels are the Cartesian product (first input
        slowest).
    actions : array_like, shape (k, m), optional
        Explicit joint levels (e.g. ``problem.actions``, the learner's), used
        instead of ``levels``.

    Raises
    ------
    InvalidParameterError
        Fewer than 2 levels, levels outside the input box, or a count that
        does not match the inputs.
    """
    m = problem.ninputs
    lo, hi = problem.input_low, problem.input_high
    if actions is not None:
        acts = np.array(actions, dtype=float)
        if acts.ndim == 1 and m == 1:
            acts = acts[:, None]
        if acts.ndim != 2 or acts.shape[1] != m or acts.shape[0] < 1:
            raise fail("actions", f"an (n_actions, {m}) array of joint input levels", acts)
        out = acts
    else:
        per = [levels] * m if isinstance(levels, (int, np.integer)) else levels
        if isinstance(per, (str, bytes)) or not isinstance(per, (Sequence, np.ndarray)) or \
                len(per) != m:
            raise fail("levels", f"an int or {m} per-input entries (int counts or level "
                       "arrays)", levels)
        axes = []
        for j, entry in enumerate(per):
            if isinstance(entry, (int, np.integer)) and not isinstance(entry, bool):
                axes.append(np.linspace(lo[j], hi[j], check_int(f"levels[{j}]", entry, 2)))
            else:
                arr = np.asarray(entry, dtype=float).ravel()
                if arr.size < 1:
                    raise fail(f"levels[{j}]", "at least one level", entry)
                axes.append(arr)
        out = grid_states(axes)
    if not np.all(np.isfinite(out)):
        raise fail("levels", "finite input levels", out)
    bad = np.flatnonzero(np.any((out < lo - 1e-12) | (out > hi + 1e-12), axis=1))
    if bad.size:
        raise InvalidParameterError(
            f"{'actions' if actions is not None else 'levels'}: expected input levels inside "
            f"the input box [{lo.tolist()}, {hi.tolist()}], got {out[bad[0]].tolist()}")
    if out.shape[0] < 2 and actions is None:
        raise fail("levels", "at least 2 joint input levels", out)
    return np.clip(out, lo, hi)


def _grid_for(problem: Problem, grid: Any) -> StateGrid:
    n = problem.nstates
    if grid is None:
        sizes: Sequence[Any] = [DEFAULT_GRID[n]] * n
    elif isinstance(grid, (int, np.integer)) and not isinstance(grid, bool):
        sizes = [grid] * n
    elif isinstance(grid, (Sequence, np.ndarray)) and not isinstance(grid, (str, bytes)):
        sizes = list(grid)
    else:
        raise fail("grid", f"an int or {n} ints (nodes per state, each >= 2)", grid)
    if len(sizes) != n or any(isinstance(s, bool) or not isinstance(s, (int, np.integer))
                              or s < 2 for s in sizes):
        raise fail("grid", f"an int or {n} ints (nodes per state, each >= 2)", grid)
    return StateGrid(problem.state_low, problem.state_high, [int(s) for s in sizes],
                     problem.periodic)


def _check_memory(grid: StateGrid, n_levels: int, memory_limit: int | None) -> int:
    need = table_bytes(grid.size, n_levels, grid.ndim) + 6 * 8 * grid.size
    have = available_memory() if memory_limit is None else int(memory_limit)
    if have is not None and need > have:
        raise InvalidParameterError(
            f"grid: expected a grid whose transition table fits in memory, got "
            f"{grid.describe()} x {n_levels} input levels needing {_gib(need)} with "
            f"{_gib(have)} available; use fewer nodes (grid=) or levels (levels=)")
    return need


def _probe_seconds(problem: Problem, grid: StateGrid, levels: np.ndarray,
                   dynamics: Dynamics) -> float:
    """CPU seconds per transition, timed on a few nodes."""
    if dynamics.table is not None:
        nodes = grid.nodes()[:16]
        start = time.perf_counter()
        dynamics.table(nodes, levels)
        return (time.perf_counter() - start) / (nodes.shape[0] * levels.shape[0])
    nodes = grid.nodes()[: 2048 if dynamics.batch is not None else 4]
    u = np.broadcast_to(levels[0], (nodes.shape[0], levels.shape[1]))
    start = time.perf_counter()
    if dynamics.batch is not None:
        dynamics.batch(nodes, u)
    else:
        for x in nodes:
            dynamics.plant.reset(x)
            dynamics.plant.step(u[0])
    return (time.perf_counter() - start) / nodes.shape[0]


def _bar(show: bool, total: int | None, desc: str, unit: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, disable=not show, leave=False,
                unit_scale=unit == "transition")


def _announce(message: str, show: bool) -> None:
    _log.info(message)
    if show:
        from tqdm import tqdm

        tqdm.write(message, file=sys.stderr)


def _solve(problem: Problem, grid: StateGrid, levels: np.ndarray, dynamics: Dynamics,
           tol: float, max_iterations: int, evaluation_sweeps: int, show: bool,
           memory_limit: int | None, workers: int = 1) -> OptimalResult:
    need = _check_memory(grid, levels.shape[0], memory_limit)
    pairs = grid.size * levels.shape[0]
    per = _probe_seconds(problem, grid, levels, dynamics)
    rough = pairs * per + _SECONDS_PER_ENTRY * pairs * grid.n_corners
    _announce(f"optimal: {problem.name} on {dynamics.describe}, {grid.describe()} x "
              f"{levels.shape[0]} input levels: {pairs:,} transitions, {_gib(need)} of "
              f"tables, roughly {rough:.0f} s", show)
    with _bar(show, pairs, "transitions", "transition") as bar:
        table = build_transitions(problem, grid, levels, dynamics, bar, workers)
    with _bar(show, None, "value iteration", "backup") as bar:
        sol = value_iteration(table, problem.gamma, tol, max_iterations, evaluation_sweeps,
                              bar)
    look = None if dynamics.batch is None else LookAheadPolicy(problem, grid, sol.value,
                                                               levels, dynamics.batch)
    return OptimalResult(
        value=sol.value.reshape(grid.sizes), axes=list(grid.centers_1d), grid=grid,
        levels=levels, policy=tabulated_policy(problem, grid, levels, sol.choice),
        lookahead=look, iterations=sol.iterations, evaluation_sweeps=sol.evaluation_sweeps,
        residual=sol.residual, tol=tol, source=dynamics.describe, table_bytes=table.nbytes,
        transition_seconds=table.seconds, solve_seconds=sol.seconds)


def _report(problem: Problem, plant: Any, result: OptimalResult,
            half: OptimalResult | None) -> OptimalReport:
    from lqrl.control.lqr import discounted_lqr
    from lqrl.evaluation.scoring import score

    design = discounted_lqr(problem)
    m = problem.ninputs

    def lqr(x: np.ndarray) -> np.ndarray:
        return design.policy(np.atleast_2d(x), problem)

    def zero(x: np.ndarray) -> np.ndarray:
        return problem.saturate_input(np.zeros((np.atleast_2d(x).shape[0], m)))

    def best(res: OptimalResult) -> float:
        pol = res.lookahead if res.lookahead is not None else res.policy
        return score(problem, pol, plant=plant)

    dp = best(result)
    gain_abs, gain_pct = headroom(dp, lqr_score := score(problem, lqr, plant=plant))
    return OptimalReport(
        problem=problem.name, plant=result.source, grid=result.grid.sizes,
        levels=int(result.levels.shape[0]), zero=score(problem, zero, plant=plant),
        saturated_lqr=lqr_score, dp=dp,
        dp_tabulated=dp if result.lookahead is None else score(problem, result.policy,
                                                               plant=plant),
        dp_half=None if half is None else best(half),
        half_grid=None if half is None else half.grid.sizes,
        headroom=gain_abs, headroom_percent=gain_pct,
        dp_policy="look-ahead" if result.lookahead is not None else "tabulated")


def optimal(problem: Problem | str, plant: Any = None, *, grid: int | Sequence[int] | None = None,
            levels: int | Sequence[Any] = 41, actions: Any = None, tol: float = 1e-6,
            check: bool = True, report: bool = True, progress: bool | None = None,
            max_iterations: int = 10_000, evaluation_sweeps: int = 500,
            memory_limit: int | None = None, workers: int = 1) -> OptimalResult:
    """The optimal-control reference of a small problem: value iteration on a grid.

    The value is iterated on a uniform grid over the state box with
    multilinear interpolation, periodic states wrapped, the transitions of
    every (node, input level) pair computed once on the dynamics, to a Bellman
    residual below ``tol``; its greedy policy is returned as an lqrl
    :class:`~lqrl.policies.TabulatedPolicy` and scored beside ``u ≡ 0`` and the
    saturated LQR (the headroom a learner has), with the same solve on a grid
    of half the resolution as a convergence check.

    Parameters
    ----------
    problem : Problem or str
        The problem, or a registry name (:func:`lqrl.problem_names`).
    plant : Plant or "model", optional
        Where the transitions come from and the scores are measured. None: the
        problem's own plant (its linear model, or the nonlinear plant of
        e.g. ``pendulum_swingup``); ``"model"``: the problem's linear model even
        where its plant differs; a plant object: that plant (its pairs made by
        :class:`~lqrl.plants.capabilities.SupportsTransitionTable` where it
        implements it, as every FMU plant does, else batch-stepped where it
        implements :class:`~lqrl.plants.capabilities.SupportsBatchSteps`, else
        one state at a time). A given plant is not closed.
    grid : int or sequence of int, optional
        Nodes per state (default 1001, 301 × 301, 51³ or 15⁴ for 1-4 states).
    levels : int or sequence
        Input levels per input (an int for every input, or per input an int or
        an array of levels); the DP uses their Cartesian product. Default 41.
    actions : array_like, shape (k, m), optional
        Explicit joint input levels instead of ``levels``, e.g. ``problem.actions``
        for the DP with the learner's own actions.
    tol : float
        Bellman residual ``‖T V - V‖∞`` at which the iteration stops (1e-6).
    check : bool
        Also solve on the grid of half the resolution and report its score.
    report : bool
        Score the policies and the baselines (:attr:`OptimalResult.report`).
    progress : bool, optional
        Print the cost and show progress bars; default: when stderr is a terminal.
    max_iterations : int
        Greedy backups at most (a :class:`~lqrl.errors.SolverError` beyond).
    evaluation_sweeps : int
        Policy-evaluation sweeps at most between two backups (0: plain value
        iteration; the result is the same, reached more slowly).
    memory_limit : int, optional
        Bytes the transition table may take (default: the memory available).
    workers : int
        Processes that make a plant's transition table where it would take more
        than about 20 s in this one (a plant stepped in Python, e.g. an FMU
        integrated by CVode), each with its own instance built from the plant's
        ``factory()``; the table's numbers are the same for any number.

    Returns
    -------
    OptimalResult

    Raises
    ------
    InvalidParameterError
        A problem of more than 4 states, a grid whose table does not fit in
        memory (the message gives the memory needed and available), bad
        ``grid``, ``levels``, ``actions``, ``tol``, ``workers`` or ``plant``.
    PlantError
        The plant fails or returns a non-finite state.
    SolverError
        No convergence within ``max_iterations``.

    Notes
    -----
    Memory: the table holds ``N L 2^n`` int32 indices and float64 weights plus
    ``N L`` rewards, ``N L (12 · 2^n + 8)`` bytes: 208 MB for 301² nodes and 41
    levels, 565 MB for 51³ and 41.
    """
    if isinstance(problem, str):
        from lqrl.problems.registry import get_problem

        problem = get_problem(problem)
    if not isinstance(problem, Problem):
        raise fail("problem", "a lqrl Problem or a registry name", type(problem).__name__)
    n = problem.nstates
    if n > MAX_STATES:
        raise fail("problem", f"a problem of at most {MAX_STATES} states for the grid DP "
                   "(its memory grows as N^n)", f"{n} states ({problem.name})")
    tol = check_positive("tol", tol)
    max_iterations = check_int("max_iterations", max_iterations, 1)
    evaluation_sweeps = check_int("evaluation_sweeps", evaluation_sweeps, 0)
    if memory_limit is not None:
        memory_limit = check_int("memory_limit", memory_limit, 1)
    workers = check_int("workers", workers, 1)
    show = sys.stderr.isatty() if progress is None else bool(progress)
    lv = input_levels(problem, levels, actions)
    state_grid = _grid_for(problem, grid)
    own = None
    if isinstance(plant, str):
        if plant != "model":
            raise fail("plant", "a plant, 'model' or None", plant)
        problem, plant = dataclasses.replace(problem, plant_factory=None), None
    elif plant is not None:
        if not (hasattr(plant, "reset") and hasattr(plant, "step") and hasattr(plant, "dt")):
            raise fail("plant", "a plant (reset, step, dt), 'model' or None",
                       type(plant).__name__)
        if abs(plant.dt - problem.dt) > 1e-12 * problem.dt:
            raise fail("plant", f"a plant with dt = {problem.dt} (the problem's)",
                       f"dt={plant.dt}")
    elif problem.plant_factory is not None:
        plant = own = problem.plant()
    try:
        dynamics = dynamics_of(problem, plant, lv)
        result = _solve(problem, state_grid, lv, dynamics, tol, max_iterations,
                        evaluation_sweeps, show, memory_limit, workers)
        half = None
        if check:
            half = _solve(problem, state_grid.coarser(), lv, dynamics, tol, max_iterations,
                          evaluation_sweeps, show, memory_limit, workers)
        if report:
            rep = _report(problem, plant, result, half)
            _announce(rep.table(), show)
            result = dataclasses.replace(result, report=rep)
        return result
    finally:
        if own is not None:
            own.close()
