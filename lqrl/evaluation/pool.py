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

The recipe and the problem go to the workers pickled by :func:`dumps`, which
sends a python-control ``StateSpace`` (whose constructor attaches local
functions that do not pickle) as the call that builds it again from its
matrices, sampling period and names.
"""

from __future__ import annotations

import atexit
import functools
import io
import pickle
from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from lqrl.plants.base import Plant
from lqrl.problems.problem import Problem

__all__ = ["SupportsFactory", "dumps", "plant_recipe", "pooled_scores", "pooled_transitions"]

#: The plant of this worker process (built once by :func:`_start`).
_PLANT: Plant | None = None
#: The problem of this worker process (sent once to :func:`_start`).
_PROBLEM: Problem | None = None


def _state_space(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: Any,
                 names: tuple[list[str], list[str], list[str], str]) -> Any:
    """The ``control.StateSpace`` of these matrices, sampling period and names."""
    import control

    inputs, outputs, states, name = names
    return control.ss(A, B, C, D, dt, inputs=inputs, outputs=outputs, states=states,
                      name=name)


class _Pickler(pickle.Pickler):
    """A pickler sending each ``control.StateSpace`` as the call that rebuilds it."""

    def __init__(self, file: io.BytesIO) -> None:
        import control

        super().__init__(file, protocol=pickle.HIGHEST_PROTOCOL)
        self._state_space_type = control.StateSpace

    def reducer_override(self, obj: Any) -> Any:
        if type(obj) is self._state_space_type:
            names = (list(obj.input_labels), list(obj.output_labels), list(obj.state_labels),
                     obj.name)
            return _state_space, (obj.A, obj.B, obj.C, obj.D, obj.dt, names)
        return NotImplemented


def dumps(obj: Any) -> bytes:
    """``obj`` pickled for a worker process (``pickle.loads`` reads it), python-control
    state-space models included.

    Raises whatever :mod:`pickle` raises for an object that does not pickle
    (a lambda, a local class).
    """
    buffer = io.BytesIO()
    _Pickler(buffer).dump(obj)
    return buffer.getvalue()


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
        dumps((recipe, problem))
    except Exception:  # a lambda in observe/actuate, a local plant class, ...
        return None
    return recipe


def _start(payload: bytes) -> None:
    """Build this worker's plant from the pickled ``(recipe, problem)``."""
    global _PLANT, _PROBLEM
    recipe, _PROBLEM = pickle.loads(payload)
    _PLANT = recipe()
    atexit.register(_PLANT.close)


def _score_one(policy: Any, states: np.ndarray, tol: float) -> float:
    from lqrl.evaluation.scoring import score

    assert _PLANT is not None and _PROBLEM is not None
    return score(_PROBLEM, policy, states, tol, plant=_PLANT)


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
                             initargs=(dumps((recipe, problem)),)) as pool:
        futures = {pool.submit(_score_one, policy, states, tol): i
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


def pooled_transitions(problem: Problem, recipe: Callable[[], Plant], x: np.ndarray,
                       levels: np.ndarray, workers: int, rows: int,
                       done: Callable[[int, np.ndarray], None]) -> None:
    """The step after a reset at each row of ``x`` under each of ``levels``, on a plant
    built by ``recipe`` (from :func:`plant_recipe` for ``problem``) in each of
    ``workers`` processes, ``rows`` rows per task.

    ``done(start, next_states)`` receives each task's rows (``x[start:start + k]``,
    next states of shape (k, L, n)) as it finishes, in any order; each is what
    the plant's own ``transition_table`` (or ``reset`` and ``step``) gives.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_start,
                             initargs=(dumps((recipe, problem)),)) as pool:
        futures = {pool.submit(_table_rows, x[lo:lo + rows], levels): lo
                   for lo in range(0, x.shape[0], rows)}
        try:
            for future in as_completed(futures):
                done(futures[future], future.result())
        except BaseException:
            for future in futures:
                future.cancel()
            raise
