"""Scoring a slow plant on every core: one plant instance per worker process.

A plant that neither batch-steps nor hands its dynamics to compiled code (an
FMU stepped through Python, a user's plant) is scored one trajectory after the
other. :func:`pooled_scores` spreads the policies to score over a
:class:`~concurrent.futures.ProcessPoolExecutor` (``spawn`` processes, as
:mod:`lqrl.reproduction.runner` uses): each worker builds its own plant once,
from a picklable *recipe* — the plant's ``factory()`` (:class:`SupportsFactory`;
:meth:`lqrl.plants.fmu.FMUPlant.factory`) or, for the problem's own plant,
:meth:`Problem.plant` — and scores the policies it is sent exactly as the
serial path does, so the scores are the same numbers in any order and with
any number of workers. :func:`pooled_transitions` spreads the rows of an
optimal-control reference's transition table the same way.
"""

from __future__ import annotations

import atexit
import functools
import pickle
from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from lqrl.plants.base import Plant
from lqrl.problems.problem import Problem

__all__ = ["SupportsFactory", "plant_recipe", "pooled_scores", "pooled_transitions"]

#: The plant of this worker process (built once by :func:`_start`).
_PLANT: Plant | None = None


@runtime_checkable
class SupportsFactory(Protocol):
    """A plant that can say how to build another instance of itself."""

    def factory(self) -> Callable[[], Plant]:
        """A picklable callable returning a new plant equal to this one."""
        ...


def _problem_plant(problem: Problem) -> Plant:
    return problem.plant()


def plant_recipe(problem: Problem, plant: Plant | None) -> Callable[[], Plant] | None:
    """A picklable callable building ``plant`` (or the problem's own plant) in a worker,
    or None where there is none (no ``factory()``, or it does not pickle)."""
    if plant is None:
        recipe: Callable[[], Plant] = functools.partial(_problem_plant, problem)
    elif isinstance(plant, SupportsFactory):
        recipe = plant.factory()
    else:
        return None
    try:
        pickle.dumps((recipe, problem))
    except Exception:  # a lambda in observe/actuate, a local plant class, ...
        return None
    return recipe


def _start(recipe: Callable[[], Plant]) -> None:
    global _PLANT
    _PLANT = recipe()
    atexit.register(_PLANT.close)


def _score_one(problem: Problem, policy: Any, states: np.ndarray, tol: float) -> float:
    from lqrl.evaluation.scoring import score

    assert _PLANT is not None
    return score(problem, policy, states, tol, plant=_PLANT)


def pooled_scores(problem: Problem, recipe: Callable[[], Plant], policies: Sequence[Any],
                  states: np.ndarray, tol: float, workers: int,
                  progress: bool = False) -> np.ndarray:
    """:func:`lqrl.evaluation.scoring.score` of each policy on a plant built by ``recipe``
    in each of ``workers`` processes; a progress bar with ``progress``."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    out = np.empty(len(policies))
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_start,
                             initargs=(recipe,)) as pool:
        futures = {pool.submit(_score_one, problem, policy, states, tol): i
                   for i, policy in enumerate(policies)}
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(futures), desc="scoring on the plant", unit="policy",
                       leave=False)
        from concurrent.futures import as_completed

        try:
            for future in as_completed(futures):
                out[futures[future]] = future.result()
                if bar is not None:
                    bar.update()
        finally:
            if bar is not None:
                bar.close()
    return out


def _table_rows(x: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """The worker's plant's step after a reset at each row of ``x`` under each level."""
    from lqrl.plants.capabilities import SupportsTransitionTable

    plant = _PLANT
    assert plant is not None
    if isinstance(plant, SupportsTransitionTable):
        return np.asarray(plant.transition_table(x, levels), dtype=float)
    out = np.empty((x.shape[0], levels.shape[0], x.shape[1]))
    for r, row in enumerate(x):
        for lv, u in enumerate(levels):
            plant.reset(row)
            out[r, lv] = plant.step(u)
    return out


def pooled_transitions(recipe: Callable[[], Plant], x: np.ndarray, levels: np.ndarray,
                       workers: int, rows: int,
                       done: Callable[[int, np.ndarray], None]) -> None:
    """The step after a reset at each row of ``x`` under each of ``levels``, on a plant
    built by ``recipe`` in each of ``workers`` processes, ``rows`` rows per task.

    ``done(start, next_states)`` receives each task's rows (``x[start:start + k]``,
    next states of shape (k, L, n)) as it finishes, in any order; each is what
    the plant's own ``transition_table`` (or ``reset`` and ``step``) gives.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_start,
                             initargs=(recipe,)) as pool:
        futures = {pool.submit(_table_rows, x[lo:lo + rows], levels): lo
                   for lo in range(0, x.shape[0], rows)}
        try:
            for future in as_completed(futures):
                done(futures[future], future.result())
        except BaseException:
            for future in futures:
                future.cancel()
            raise
