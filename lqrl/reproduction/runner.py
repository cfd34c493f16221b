"""Running the independent learning runs: the worker function and the executors.

Every run goes through one :class:`concurrent.futures.Executor` interface:
:func:`open_executor` yields either a local
:class:`~concurrent.futures.ProcessPoolExecutor` or the executor of a
:class:`dask.distributed.Client` connected to an existing cluster, and
:func:`execute` is the single loop that submits runs and hands each finished
one to a callback. :func:`run_one` is the module-level worker function; it takes
and returns plain picklable values, so it runs unchanged in a local process or
on a remote Dask worker.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from lqrl._validation import check_int, check_positive, fail
from lqrl.errors import ClusterError, DependencyError, InvalidParameterError, LqrlError
from lqrl.reproduction.config import FORMAT_VERSION, ReproduceConfig
from lqrl.reproduction.shipping import FMUPayload, materialise

__all__ = ["ClusterError", "DaskExecutor", "RunTask", "default_workers", "execute",
           "open_executor", "run_one"]

#: Install command printed when Dask is missing.
DASK_INSTALL = 'pip install "lqrl[dask]"'


@dataclass(frozen=True)
class RunTask:
    """One run to compute: plain values only, so it pickles anywhere.

    Attributes
    ----------
    settings : dict
        :meth:`ReproduceConfig.to_dict` of the reproduction.
    algorithm : str
        The learner variant (:data:`~lqrl.reproduction.config.VARIANTS`).
    run : int
    entropy : int
        Entropy of the root :class:`numpy.random.SeedSequence`.
    spawn_key : tuple of int
        Spawn key of the run's sequence, ``(variant index, run)``.
    """

    settings: dict[str, Any]
    algorithm: str
    run: int
    entropy: int
    spawn_key: tuple[int, ...]

    @classmethod
    def make(cls, config: ReproduceConfig, algorithm: str, run: int,
             seed: np.random.SeedSequence) -> RunTask:
        """The task of ``(algorithm, run)`` (``algorithm`` a variant) with its seed."""
        return cls(config.to_dict(), algorithm, run, int(seed.entropy),
                   tuple(int(k) for k in seed.spawn_key))


def run_one(settings: dict[str, Any], algorithm: str, run: int, entropy: int,
            spawn_key: Sequence[int], fmu: FMUPayload | None = None, *,
            tensorboard: str | None = None) -> dict[str, Any]:
    """Learn and evaluate one run; the worker function of every executor.

    The plant is built here from ``settings["plant"]`` and closed after the run.

    Parameters
    ----------
    settings : dict
        :meth:`ReproduceConfig.to_dict`.
    algorithm : {"monotone", "online", "monotone-lqr-init"}
        The learner variant; the run learns with
        :meth:`ReproduceConfig.train_config` of it.
    run : int
        Run index (recorded, and part of the seed through ``spawn_key``).
    entropy, spawn_key
        Reconstruct the run's :class:`numpy.random.SeedSequence`.
    fmu : FMUPayload, optional
        The FMU of an ``fmu:`` plant, sent along for a worker that does not have
        the file: checked against its SHA-256 and written to this machine's
        cache (:func:`lqrl.reproduction.shipping.materialise`), and the plant is
        built from there.
    tensorboard : str, optional
        A folder on this machine's file system: the run writes its TensorBoard
        scalars into ``tensorboard/VARIANT/run-NNN``
        (:func:`lqrl.watch.tensorboard.run_folder`) while it goes on, as ``lqrl
        train --tensorboard`` does (a :class:`~lqrl.watch.tensorboard.TensorBoardWriter`
        watching :func:`~lqrl.training.run_experiment`), replacing what an earlier
        computation of the run wrote there. The record is the same with or
        without it.

    Returns
    -------
    dict
        The run record: ``algorithm`` (the variant), ``run``, ``seed`` (``entropy``,
        ``spawn_key``), ``times`` and ``scores`` of the snapshots,
        ``final_params`` (policy parameters of the last snapshot),
        ``wall_time_s`` (learning), ``eval_time_s``, ``n_steps``,
        ``n_improvements``, ``qp_solve_ms`` (every QP solve, monotone variants only),
        ``qp_failures`` and the worker's ``lqrl_version``.
    """
    from lqrl import __version__
    from lqrl.plants.spec import other_plant
    from lqrl.problems.registry import get_problem
    from lqrl.training import run_experiment

    config = ReproduceConfig.from_dict(settings)
    problem = get_problem(config.problem)
    seq = np.random.SeedSequence(entropy, spawn_key=tuple(spawn_key))
    spec = config.plant if fmu is None else materialise(config.plant, fmu)
    plant = other_plant(spec, problem)
    watcher = None
    try:
        if tensorboard is not None:
            from lqrl.watch.tensorboard import TensorBoardWriter, run_folder

            watcher = TensorBoardWriter(run_folder(tensorboard, algorithm, run), restart=True)
        result = run_experiment(config.train_config(algorithm), problem, plant, seed=seq,
                                watcher=watcher)
    finally:
        if watcher is not None:
            watcher.on_end()            # ended by the run already; closing twice is safe
        if plant is not None:
            plant.close()
    lr = result.learning
    record = {
        "format": FORMAT_VERSION,
        "lqrl_version": __version__,
        "algorithm": algorithm,
        "run": int(run),
        "seed": {"entropy": int(entropy), "spawn_key": [int(k) for k in spawn_key]},
        "times": [float(t) for t in result.times],
        "scores": [float(s) for s in result.scores],
        "final_params": np.asarray(lr.params[-1], dtype=float).tolist(),
        "wall_time_s": float(lr.wall_time_s),
        "eval_time_s": float(result.eval_time_s),
        "n_steps": int(lr.n_steps),
        "n_improvements": int(lr.n_improvements),
        "qp_solve_ms": [float(t) for t in np.asarray(lr.qp_solve_ms, dtype=float)],
        "qp_failures": int(lr.qp.get("failures", 0)) if lr.qp else 0,
    }
    if result.scores_plant is not None:     # scored on a plant other than the model too
        record["scores_plant"] = [float(s) for s in result.scores_plant]
    return record


def default_workers() -> int:
    """CPU cores available to this process (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


#: Thread-count variables of the BLAS/OpenMP libraries numpy and CasADi may use.
THREAD_VARIABLES: tuple[str, ...] = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                     "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")


@contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Let child processes started meanwhile use one BLAS/OpenMP thread each.

    Each worker already has a core of its own; threaded BLAS on top of that
    oversubscribes the cores, and OpenBLAS's spinning threads then slow a run
    down several times on a loaded machine. Dask's nanny does the same for its
    worker processes. Variables the user has set are left alone; the others
    are removed again afterwards.
    """
    added = [name for name in THREAD_VARIABLES if name not in os.environ]
    for name in added:
        os.environ[name] = "1"
    try:
        yield
    finally:
        for name in added:
            os.environ.pop(name, None)


def _die_with_parent(parent: int) -> None:
    """Pool initializer: end this worker when the process that started it ends.

    On Linux the kernel delivers SIGKILL when the parent dies
    (``prctl(PR_SET_PDEATHSIG)``); elsewhere a daemon thread polls the parent
    id. Ctrl-C is left to the parent, which stops its workers itself (no
    traceback from every worker).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    armed = False
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
        except (OSError, AttributeError):  # pragma: no cover - no prctl
            armed = False
    if os.getppid() != parent:      # the parent died before the guard was armed
        os._exit(1)
    if not armed:  # pragma: no cover - not Linux
        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(0.5)
            os._exit(1)

        threading.Thread(target=watch, name="lqrl-parent-watchdog", daemon=True).start()


#: ``PR_SET_PDEATHSIG`` of ``<linux/prctl.h>``.
_PR_SET_PDEATHSIG = 1


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Terminate the pool's worker processes now (after an error or interrupt)."""
    terminate = getattr(pool, "terminate_workers", None)    # Python >= 3.14
    if terminate is not None:  # pragma: no cover - newer Python
        terminate()
        return
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        with contextlib.suppress(OSError, ValueError, AttributeError):
            proc.terminate()


@contextmanager
def _local_pool(workers: int, isolate: bool) -> Iterator[tuple[Executor, dict[str, Any]]]:
    # "spawn" everywhere: the same behaviour on Linux, macOS and Windows, and no
    # fork of a process that holds CasADi/BLAS threads. ``isolate`` gives every
    # run a fresh process (FMU plants: fmpy has leaked across many instances).
    with _single_threaded_children():
        pool = ProcessPoolExecutor(max_workers=workers,
                                   mp_context=multiprocessing.get_context("spawn"),
                                   max_tasks_per_child=1 if isolate else None,
                                   initializer=_die_with_parent, initargs=(os.getpid(),))
        try:
            yield pool, {"executor": "local process pool", "workers": workers}
        except BrokenProcessPool as exc:
            _stop_workers(pool)
            raise ClusterError("workers: a worker process died while computing a run (killed, "
                               "or out of memory); finished runs are kept, continue with "
                               "--resume") from exc
        except BaseException:
            _stop_workers(pool)     # runs in progress are lost either way; do not wait
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def _check_address(address: str) -> None:
    from distributed.comm.addressing import parse_address

    try:
        parse_address(address, strict=True)
    except (ValueError, TypeError) as exc:
        raise fail("scheduler", "an address such as tcp://HOST:PORT", address) from exc


@contextmanager
def _quiet_dask() -> Iterator[None]:
    """Keep Dask's own logging and the destructor of a half-built client off the
    terminal: every failure is reported once, by lqrl, in one line."""
    import gc
    import logging

    names = [n for n in list(logging.root.manager.loggerDict)
             if n.split(".")[0] in ("distributed", "tornado", "asyncio")]
    loggers = [logging.getLogger(n) for n in {"distributed", "tornado", "asyncio", *names}]
    levels = [lg.level for lg in loggers]
    hook = sys.unraisablehook
    for lg in loggers:
        lg.setLevel(logging.CRITICAL)
    sys.unraisablehook = lambda unraisable: None
    try:
        yield
    finally:
        gc.collect()                 # a failed Client's __del__ runs here, silenced
        sys.unraisablehook = hook
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


def _wait_for_workers(client: Any, address: str, timeout: float) -> int:
    """Wait until the cluster has a worker; print progress; the number of workers."""
    deadline = time.monotonic() + timeout
    n = len(client.scheduler_info().get("workers", {}))
    if n:
        return n
    print(f"reproduce: waiting up to {timeout:g} s for a Dask worker at {address}",
          file=sys.stderr, flush=True)
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise ClusterError(f"scheduler: expected at least one Dask worker at {address}, "
                               f"got none within {timeout:g} s (--worker-timeout); start "
                               f"one with: dask worker {address}")
        try:
            client.wait_for_workers(1, timeout=min(left, 10.0))
        except (TimeoutError, OSError):
            pass
        except Exception as exc:     # the client closed: the scheduler went away
            raise _lost(address, exc) from None
        if client.status in ("closing", "closed"):
            raise _lost(address, None)
        n = len(client.scheduler_info().get("workers", {}))
        if n:
            return n
        print(f"reproduce: still no Dask worker at {address}, "
              f"{max(0.0, deadline - time.monotonic()):.0f} s left", file=sys.stderr, flush=True)


def _lost(address: str, exc: BaseException | None) -> ClusterError:
    why = "" if exc is None else f" ({type(exc).__name__}: {' '.join(str(exc).split())})"
    return ClusterError(f"scheduler: the Dask scheduler at {address} went away{why}; finished "
                        "runs are kept, continue with --resume")


class DaskExecutor(Executor):
    """The executor of a :class:`distributed.Client` that can also send an object to
    every worker once (:meth:`ship`)."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self._executor = client.get_executor(pure=False)

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Any:
        """Run ``fn(*args, **kwargs)`` on the cluster; a concurrent.futures Future."""
        return self._executor.submit(fn, *args, **kwargs)

    def ship(self, value: Any) -> Any:
        """``value`` on every worker (scattered, broadcast): a Dask future that task
        arguments may name."""
        return self.client.scatter(value, broadcast=True)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Stop accepting tasks (the client stays open)."""
        self._executor.shutdown(wait=wait)


@contextmanager
def _dask(address: str, timeout: float,
          worker_timeout: float = 60.0) -> Iterator[tuple[Executor, dict[str, Any]]]:
    try:
        from distributed import Client
    except ImportError as exc:
        raise DependencyError(
            f"scheduler: Dask is needed for --scheduler {address}; install it with "
            f"{DASK_INSTALL}") from exc
    _check_address(address)
    with _quiet_dask():
        try:
            client = Client(address, timeout=timeout, set_as_default=False)
        except (OSError, ValueError, TimeoutError) as exc:
            msg = " ".join(str(exc).split())
            raise InvalidParameterError(
                f"scheduler: expected a reachable Dask scheduler, got {address!r} "
                f"(no connection within {timeout:g} s: {msg})") from None
        try:
            n = _wait_for_workers(client, address, worker_timeout)
            executor = DaskExecutor(client)
            try:
                yield executor, {"executor": "dask.distributed", "scheduler": address,
                                 "workers": n}
            except (LqrlError, KeyboardInterrupt, GeneratorExit):
                raise
            except Exception as exc:       # the cluster, not a run, failed: one line
                msg = " ".join(str(exc).split()) or type(exc).__name__
                raise ClusterError(f"scheduler: the Dask cluster at {address} failed while "
                                   f"computing runs ({type(exc).__name__}: {msg}); finished "
                                   "runs are kept, continue with --resume") from None
            finally:
                with contextlib.suppress(Exception):
                    executor.shutdown(wait=False)
        finally:
            with contextlib.suppress(Exception):
                client.close(timeout=min(timeout, 5.0))


@contextmanager
def open_executor(workers: int | None = None, scheduler: str | None = None, *,
                  scheduler_timeout: float = 5.0, worker_timeout: float = 60.0,
                  plant: str = "linear",
                  max_tasks: int | None = None) -> Iterator[tuple[Executor, dict[str, Any]]]:
    """The executor that computes the runs, and a description of it.

    Parameters
    ----------
    workers : int, optional
        Local worker processes; default one per CPU core (capped at
        ``max_tasks``). Not allowed together with ``scheduler``.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://HOST:PORT``); the runs go
        to its cluster through :meth:`distributed.Client.get_executor`.
    scheduler_timeout : float
        Seconds to wait for the scheduler before giving up (5).
    worker_timeout : float
        Seconds to wait for the cluster to have a worker (60), printing
        progress; then :class:`ClusterError`.
    plant : str
        Plant specification; FMU plants get one fresh process per run.
    max_tasks : int, optional
        Number of runs to compute (caps the local pool's size).

    Yields
    ------
    executor : concurrent.futures.Executor
    info : dict
        ``executor`` (kind), ``workers`` and, for Dask, ``scheduler``.

    Raises
    ------
    DependencyError
        ``scheduler`` given but Dask is not installed.
    InvalidParameterError
        Bad ``workers``, or the scheduler does not answer within the timeout.
    ClusterError
        No Dask worker within ``worker_timeout``, or the cluster failed meanwhile.
    """
    if scheduler is not None:
        if workers is not None:
            raise fail("workers", "no value with --scheduler (the cluster has its workers)",
                       workers)
        if not isinstance(scheduler, str) or not scheduler:
            raise fail("scheduler", "an address such as tcp://HOST:PORT", scheduler)
        timeout = check_positive("scheduler_timeout", scheduler_timeout)
        wait = check_positive("worker_timeout", worker_timeout)
        with _dask(scheduler, timeout, wait) as pair:
            yield pair
        return
    n = default_workers() if workers is None else check_int("workers", workers, 1)
    if max_tasks is not None:
        n = max(1, min(n, max_tasks))
    with _local_pool(n, plant.startswith("fmu:")) as pair:
        yield pair


def execute(executor: Executor, tasks: Sequence[RunTask],
            on_result: Callable[[dict[str, Any]], None],
            fmu: FMUPayload | None = None, tensorboard: str | None = None) -> None:
    """Compute ``tasks`` on ``executor``; call ``on_result(record)`` as each finishes.

    ``on_result`` runs in the calling thread, in completion order. If it or a
    run raises (or the user interrupts), the runs not yet started are cancelled
    and the exception propagates; finished runs already handed over are kept.
    ``fmu`` goes with every run (sent once to each worker where the executor
    can :meth:`DaskExecutor.ship` it). With ``tensorboard`` (a folder the workers
    can write: a local executor's) each run writes its TensorBoard scalars there
    while it goes on (:func:`run_one`).
    """
    ship = getattr(executor, "ship", None)
    sent = ship(fmu) if fmu is not None and ship is not None else fmu
    extra = () if fmu is None else (sent,)
    live = {} if tensorboard is None else {"tensorboard": str(tensorboard)}
    futures = [executor.submit(run_one, t.settings, t.algorithm, t.run, t.entropy, t.spawn_key,
                               *extra, **live) for t in tasks]
    try:
        for future in as_completed(futures):
            on_result(future.result())
    except BaseException:
        for future in futures:
            future.cancel()
        raise
