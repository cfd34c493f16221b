"""Scoring a slow plant on every core: this process and worker processes, one plant each.

A plant that neither batch-steps nor hands its dynamics to compiled code (an
FMU stepped through Python, a user's plant) is scored one trajectory after the
other. :func:`pooled_scores` spreads that work over ``workers`` processes in
all: this process, on the plant it already has open, and ``workers - 1``
worker processes of a :class:`~concurrent.futures.ProcessPoolExecutor`. Each
worker builds its own plant once, from a picklable *recipe* -- the plant's
``factory()`` (:class:`SupportsFactory`; :meth:`lqrl.plants.fmu.FMUPlant.factory`)
or, for the problem's own plant, :meth:`Problem.plant` -- while this process
already works. On POSIX the workers are forked from a server process that
has lqrl imported (the ``forkserver`` of :mod:`multiprocessing`, booted by
:func:`prepare_workers` or by the first call, and serving every later one),
so a worker starts in milliseconds with nothing of this process but its
recipe; elsewhere they are ``spawn`` processes that import lqrl themselves.
Their CPU time is in :func:`worker_cpu_seconds`.

Tasks are handed out one at a time to whichever process is free (this one
between two of its own tasks, a worker as soon as its previous result
arrives), so no task waits behind another process's. A task is one policy on
all the initial states, except for the last policies, which are cut into
slices of their initial states so that the processes finish together. Each
return depends only on its policy and its initial state (every trajectory
starts with a reset), so the scores are the serial path's, bit for bit, for
any number of workers and in any order. :func:`pooled_transitions` spreads
the rows of an optimal-control reference's transition table the same way.

The workers live for one call (the server for the program). An error in a
worker is raised here as it was raised there; a worker that dies (a crash in
the plant's library) is a :class:`~lqrl.errors.PlantError`; an error or an
interrupt (Ctrl-C) in this process stops the hand-out. In every case the
workers finish the task they are on (a terminal's Ctrl-C interrupts theirs
too) and have exited before the call returns or raises.

The recipe and the problem go to the workers pickled by :func:`dumps`, which
sends a python-control ``StateSpace`` (whose constructor attaches local
functions that do not pickle) as the call that builds it again from its
matrices, sampling period and names.
"""

from __future__ import annotations

import atexit
import functools
import io
import itertools
import os
import pickle
import queue
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from typing import Any, Protocol, runtime_checkable

import numpy as np

from lqrl.errors import PlantError
from lqrl.plants.base import Plant
from lqrl.problems.problem import Problem

__all__ = ["SupportsFactory", "dumps", "plant_recipe", "pooled_scores", "pooled_transitions",
           "prepare_workers", "score_tasks", "worker_cpu_seconds"]

#: The plant of this worker process (built once by :func:`_start`).
_PLANT: Plant | None = None
#: The problem of this worker process (sent once to :func:`_start`).
_PROBLEM: Problem | None = None
#: This worker process's name in the caller's CPU count (its id and start time).
_IDENTITY: tuple[int, int] = (0, 0)
#: What building this worker's plant raised, re-raised by every task it is sent.
_START_ERROR: BaseException | None = None
#: Slices each of the last policies is cut into (one last policy per process).
_TAIL_SLICES = 5
#: Seconds between two looks of the hand-out thread at a stop request.
_POLL_S = 0.1
#: CPU seconds of each worker process of this process's pools (by its identity), as of
#: its latest result.
_WORKER_CPU: dict[tuple[int, int], float] = {}
_WORKER_CPU_LOCK = threading.Lock()
#: What the process the workers are forked from imports once, before any worker starts
#: (with the compiled FMU step, whose machine code numba loads from its cache).
_PRELOAD = ["lqrl.evaluation.pool", "lqrl.evaluation.scoring", "lqrl.plants.fmu",
            "lqrl.plants.fmu_compiled"]


def _context() -> Any:
    """The ``forkserver`` context with lqrl preloaded where the platform has it (POSIX),
    else ``spawn``."""
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(_PRELOAD)
    return context


def prepare_workers() -> None:
    """Start, in the background, the process worker processes are forked from, so that
    those :func:`pooled_scores` and :func:`pooled_transitions` start later find lqrl
    imported and begin within milliseconds (the ``forkserver`` of
    :mod:`multiprocessing`, with lqrl preloaded; it lives as long as this process).

    Returns at once. Does nothing where worker processes are spawned (Windows).
    """
    if _context().get_start_method() == "forkserver":
        from multiprocessing import forkserver

        forkserver.ensure_running()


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


# -- in the worker processes ----------------------------------------------------------
def _start(payload: bytes) -> None:
    """Build this worker's plant from the pickled ``(recipe, problem)``; what that
    raises is kept and raised by each task, so it reaches the caller as it is."""
    global _PLANT, _PROBLEM, _START_ERROR, _IDENTITY
    _IDENTITY = (os.getpid(), time.time_ns())
    try:
        recipe, _PROBLEM = pickle.loads(payload)
        _PLANT = recipe()
    except BaseException as exc:  # sent to the caller with the first task
        _START_ERROR = exc
        return
    atexit.register(_PLANT.close)


def worker_cpu_seconds() -> float:
    """CPU seconds used so far by all the worker processes this process's
    :func:`pooled_scores` and :func:`pooled_transitions` calls have started (each
    as of its latest result): workers forked from a server are not this process's
    children, so ``resource.getrusage(RUSAGE_CHILDREN)`` does not count them."""
    with _WORKER_CPU_LOCK:
        return float(sum(_WORKER_CPU.values()))


def _timed(function: Callable[[Any], Any], task: Any) -> tuple[Any, tuple[int, int], float]:
    """``function(task)`` in a worker, with the worker's identity and CPU seconds."""
    return function(task), _IDENTITY, time.process_time()


def _worker_plant() -> tuple[Plant, Problem]:
    if _START_ERROR is not None:
        raise _START_ERROR
    assert _PLANT is not None and _PROBLEM is not None
    return _PLANT, _PROBLEM


def _ready(_: Any = None) -> None:
    """A first task: returns once the worker's plant is built (or raises why not)."""
    _worker_plant()


def _returns_on(plant: Plant, problem: Problem, task: tuple[Any, np.ndarray, float]
                ) -> np.ndarray:
    from lqrl.evaluation.scoring import state_returns

    policy, states, tol = task
    return state_returns(problem, policy, states, tol, plant=plant)


def _worker_returns(task: tuple[Any, np.ndarray, float]) -> np.ndarray:
    plant, problem = _worker_plant()
    return _returns_on(plant, problem, task)


def _table_on(plant: Plant, task: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """``plant``'s step after a reset at each row of ``x`` under each level."""
    from lqrl.plants.capabilities import SupportsTransitionTable

    x, levels = task

    if isinstance(plant, SupportsTransitionTable):
        return np.asarray(plant.transition_table(x, levels), dtype=float)
    out = np.empty((x.shape[0], levels.shape[0], x.shape[1]))
    for r, row in enumerate(x):
        for lv, u in enumerate(levels):
            plant.reset(row)
            out[r, lv] = plant.step(u)
    return out


def _worker_table(task: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    plant, _ = _worker_plant()
    return _table_on(plant, task)


# -- in the calling process -----------------------------------------------------------
class _HandOut:
    """Task indices handed out in order, each once, to whichever process asks first."""

    def __init__(self, count: int) -> None:
        self._next = itertools.count()
        self._count = count
        self._taken = 0
        self._lock = threading.Lock()
        self.stopped = threading.Event()

    def take(self) -> int | None:
        """The next task's index, or None when all are out or the hand-out stopped."""
        with self._lock:
            if self.stopped.is_set():
                return None
            index = next(self._next)
            self._taken = min(index + 1, self._count)
            return index if index < self._count else None

    def left(self) -> int:
        """The tasks not handed out yet."""
        with self._lock:
            return self._count - self._taken


_END = object()


def _dispatch(pool: Any, processes: int, tasks: Sequence[Any], remote: Callable[[Any], Any],
              hand_out: _HandOut, finished: queue.SimpleQueue[Any],
              failure: list[BaseException], what: str) -> None:
    """Keep a task at each worker process and one queued behind it (while more than two
    per process are left: a worker then never waits for this process to hand it the
    next), hand out the next when a worker's result arrives, and put ``(index,
    result)`` on ``finished``; ``_END`` last."""
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    inflight: dict[Future[Any], int | None] = {}

    def top_up() -> None:
        while len(inflight) < processes * (2 if hand_out.left() > 2 * processes else 1):
            following = hand_out.take()
            if following is None:
                return
            inflight[pool.submit(_timed, remote, tasks[following])] = following

    try:
        for _ in range(processes):
            inflight[pool.submit(_timed, _ready, None)] = None
        while inflight and not hand_out.stopped.is_set():
            ready, _ = wait(inflight, timeout=_POLL_S, return_when=FIRST_COMPLETED)
            for future in ready:
                index = inflight.pop(future)
                result, worker, seconds = future.result()
                with _WORKER_CPU_LOCK:
                    _WORKER_CPU[worker] = seconds
                if index is not None:
                    finished.put((index, result))
            top_up()
    except BrokenProcessPool as exc:
        failure.append(PlantError(
            f"{what}: a worker process stopped abruptly (a crash in the plant's library, "
            f"the process was killed, or a script that starts the work at import, without "
            f"an 'if __name__ == \"__main__\":' guard): {exc}"))
    except BaseException as exc:  # raised by the calling thread
        failure.append(exc)
    finally:
        if failure:
            hand_out.stopped.set()
        finished.put(_END)


def _spread(problem: Problem, recipe: Callable[[], Plant], tasks: Sequence[Any],
            remote: Callable[[Any], Any], local: Callable[[Any], Any] | None,
            done: Callable[[int, Any], None], processes: int, what: str) -> None:
    """Each task once: ``remote(task)`` in one of ``processes`` worker processes (each
    with a plant built by ``recipe``) or ``local(task)`` in this thread, whichever is
    free first; ``done(index, result)`` in this thread as each finishes."""
    hand_out = _HandOut(len(tasks))
    if not tasks:
        return
    if processes < 1:
        assert local is not None
        while (index := hand_out.take()) is not None:
            done(index, local(tasks[index]))
        return
    from concurrent.futures import ProcessPoolExecutor

    finished: queue.SimpleQueue[Any] = queue.SimpleQueue()
    failure: list[BaseException] = []
    pool = ProcessPoolExecutor(max_workers=processes, mp_context=_context(),
                               initializer=_start, initargs=(dumps((recipe, problem)),))
    thread = threading.Thread(target=_dispatch, name="lqrl-pool-hand-out", daemon=True,
                              args=(pool, processes, tasks, remote, hand_out, finished,
                                    failure, what))
    try:
        thread.start()
        ended = False
        while local is not None and (index := hand_out.take()) is not None:
            done(index, local(tasks[index]))
            ended = ended or _drain(finished, done, block=False)
        if not ended:
            _drain(finished, done, block=True)
        if failure:
            raise failure[0]
    finally:
        hand_out.stopped.set()
        if thread.ident is not None:
            thread.join()
        pool.shutdown(wait=True, cancel_futures=True)


def _drain(finished: queue.SimpleQueue[Any], done: Callable[[int, Any], None],
           block: bool) -> bool:
    """Pass the results on ``finished`` to ``done`` (with ``block``: until ``_END``);
    True once ``_END`` is taken."""
    while True:
        try:
            item = finished.get(timeout=_POLL_S) if block else finished.get_nowait()
        except queue.Empty:
            if block:
                continue
            return False
        if item is _END:
            return True
        done(*item)


def score_tasks(policies: int, states: int, processes: int) -> list[tuple[int, int, int]]:
    """The tasks :func:`pooled_scores` hands out, in order: ``(policy, first, end)``
    scores that policy on the initial states ``first:end``.

    Whole policies first; each of the last ``processes`` policies (all of them if
    there are fewer) cut into up to five slices, so that the processes finish
    within about a fifth of a policy's time of each other.
    """
    cut = min(policies, processes)
    tasks = [(p, 0, states) for p in range(policies - cut)]
    edges = np.unique(np.linspace(0, states, min(states, _TAIL_SLICES) + 1).round().astype(int))
    for p in range(policies - cut, policies):
        tasks.extend((p, int(lo), int(hi)) for lo, hi in itertools.pairwise(edges))
    return tasks


def pooled_scores(problem: Problem, recipe: Callable[[], Plant], policies: Sequence[Any],
                  states: np.ndarray, tol: float, workers: int,
                  progress: bool = False, plant: Plant | None = None) -> np.ndarray:
    """:func:`lqrl.evaluation.scoring.score` of each policy, on ``workers`` processes.

    Parameters
    ----------
    problem : Problem
    recipe : callable
        Builds the plant in a worker process (:func:`plant_recipe`).
    policies : sequence of Policy
    states : ndarray, shape (M, nstates)
        The initial states of every score.
    tol : float
        Truncation tolerance of each return.
    workers : int
        Processes that score, this one included where ``plant`` is given
        (``workers - 1`` are started), else all started.
    progress : bool
        Show a progress bar (one step per policy scored).
    plant : Plant, optional
        The plant this process scores on meanwhile (left open); the one
        ``recipe`` builds anew, e.g. the plant whose ``factory()`` it is.

    Returns
    -------
    ndarray, shape (len(policies),)
        The scores, each equal to ``score(problem, policy, states, tol, plant=...)``.
    """
    count = len(policies)
    out = np.empty(count)
    processes = workers if plant is None else workers - 1   # the caller is one of them
    plan = score_tasks(count, len(states), max(workers, 1))
    processes = min(processes, len(plan))
    tasks = [(policies[p], states[lo:hi], tol) for p, lo, hi in plan]
    per_state = np.empty((count, len(states)))
    left = np.bincount([p for p, _, _ in plan], minlength=count)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=count, desc="scoring on the plant", unit="policy", leave=False)

    def done(index: int, values: np.ndarray) -> None:
        p, lo, hi = plan[index]
        per_state[p, lo:hi] = values
        left[p] -= 1
        if left[p] == 0:                     # the mean of the whole row, as score takes it
            out[p] = float(np.mean(per_state[p]))
            if bar is not None:
                bar.update()

    local = None if plant is None else functools.partial(_returns_on, plant, problem)
    try:
        _spread(problem, recipe, tasks, _worker_returns, local, done, processes,
                "scoring on the plant")
    finally:
        if bar is not None:
            bar.refresh()                    # the last count is drawn (tqdm skips some)
            bar.close()
    return out


def pooled_transitions(problem: Problem, recipe: Callable[[], Plant], x: np.ndarray,
                       levels: np.ndarray, workers: int, rows: int,
                       done: Callable[[int, np.ndarray], None],
                       plant: Plant | None = None) -> None:
    """The step after a reset at each row of ``x`` under each of ``levels``, on
    ``workers`` processes, ``rows`` rows per task.

    Each worker process steps a plant built by ``recipe`` (from
    :func:`plant_recipe` for ``problem``); with ``plant``, this process steps
    that one meanwhile and ``workers - 1`` processes are started.
    ``done(start, next_states)`` receives each task's rows (``x[start:start + k]``,
    next states of shape (k, L, n)) as it finishes, in any order, in this
    thread; each is what the plant's own ``transition_table`` (or ``reset``
    and ``step``) gives.
    """
    starts = list(range(0, x.shape[0], rows))
    tasks = [(x[lo:lo + rows], levels) for lo in starts]
    processes = min(workers if plant is None else workers - 1, len(tasks))
    local = None if plant is None else functools.partial(_table_on, plant)
    _spread(problem, recipe, tasks, _worker_table, local,
            lambda index, nxt: done(starts[index], nxt), processes, "transitions")
