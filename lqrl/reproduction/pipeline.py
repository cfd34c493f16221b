"""``reproduce``: the paper's experiment end to end, resumable.

Order of work: check the settings and the output directory (nothing is written
yet), open the executor (a local process pool, or connect to a Dask
scheduler), write ``config.json``, compute the runs not on disk yet -- each is
persisted the moment it finishes -- and finally build every output file from
the run files on disk (:func:`lqrl.reproduction.outputs.write_outputs`).

With ``tensorboard``, the workers of the local process pool write each run's
TensorBoard scalars while it goes on; where the workers' files are not this
machine's (a Dask cluster, an executor of the caller's) this process writes
each run from its record when it arrives, and it writes the runs kept from an
earlier call (``resume``) whose folders do not show them yet.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from tqdm import tqdm

from lqrl._validation import check_positive, fail
from lqrl.errors import ResultsError
from lqrl.plants.spec import make_plant, resolve_spec
from lqrl.problems.registry import get_problem
from lqrl.reproduction.config import ReproduceConfig, run_seeds
from lqrl.reproduction.outputs import write_outputs
from lqrl.reproduction.runner import RunTask, execute, open_executor
from lqrl.reproduction.shipping import fmu_payload
from lqrl.reproduction.store import ResultsStore

__all__ = ["OUTPUT_FILES", "ReproductionResult", "reproduce"]

#: The final files written into the output directory.
OUTPUT_FILES: tuple[str, ...] = ("curves.csv", "summary.json", "fig1.png", "fig1.pdf",
                                 "fig2.png", "fig2.pdf", "report.md")


@dataclass
class ReproductionResult:
    """What :func:`reproduce` returns.

    Attributes
    ----------
    out : Path
        The output directory.
    summary : dict
        Content of ``summary.json``.
    computed, loaded : int
        Runs computed by this call, and runs found on disk (``resume``).
    """

    out: Path
    summary: dict[str, Any]
    computed: int
    loaded: int

    @property
    def files(self) -> list[Path]:
        """Paths of the final files."""
        return [self.out / name for name in OUTPUT_FILES]


class _TensorBoardRuns:
    """The TensorBoard folder of a reproduction, for the runs this process writes from
    their records (:func:`lqrl.watch.tensorboard.write_record`) with what the live
    writer of a worker has: the LQR reference lines and the run's configuration."""

    def __init__(self, logdir: str | os.PathLike, config: ReproduceConfig) -> None:
        from lqrl.watch.tensorboard import check_available

        check_available()                    # a missing tensorboardX fails before any run
        self.logdir = Path(os.path.abspath(logdir))    # the workers' folder may differ
        self.config = config
        self.problem = get_problem(config.problem)
        self._references: dict[str, float] = {}

    def _lqr(self, on_plant: bool) -> float:
        from lqrl.evaluation.scoring import lqr_score

        if not on_plant:
            return lqr_score(self.problem, self.config.eval_tol)
        with make_plant(self.config.plant, self.problem) as plant:
            return lqr_score(self.problem, self.config.eval_tol, plant)

    def references(self, record: dict[str, Any]) -> dict[str, float]:
        """The reference lines of ``record``'s folder (each scored once)."""
        names = ["lqr_model", *(["lqr_plant"] if "scores_plant" in record else [])]
        for name in names:
            if name not in self._references:
                self._references[name] = self._lqr(name == "lqr_plant")
        return {name: self._references[name] for name in names}

    def write(self, record: dict[str, Any]) -> None:
        """Write one run from its record."""
        from lqrl.watch.tensorboard import write_record

        train = self.config.train_config(record["algorithm"])
        write_record(record, self.logdir, dt=self.problem.dt, config=train.lspi,
                     references=self.references(record),
                     description=json.dumps(train.to_dict()))

    def complete(self, records: dict[str, list[dict[str, Any]]]) -> None:
        """Write the runs of ``records`` whose folders do not show every snapshot."""
        from lqrl.watch.tensorboard import has_record

        for rec in (r for runs in records.values() for r in runs):
            lspi = self.config.train_config(rec["algorithm"]).lspi
            if not has_record(rec, self.logdir, dt=self.problem.dt, config=lspi):
                self.write(rec)


@contextmanager
def _given(executor: Executor) -> Iterator[tuple[Executor, dict[str, Any]]]:
    yield executor, {"executor": type(executor).__name__, "workers": None}


def _check_plant(spec: str, problem: str) -> None:
    """Build and close the plant once here, so a bad ``--plant`` fails before any run."""
    make_plant(spec, get_problem(problem)).close()


def reproduce(config: ReproduceConfig | None = None, out: str | os.PathLike = "results", *,
              workers: int | None = None, scheduler: str | None = None,
              scheduler_timeout: float = 5.0, worker_timeout: float = 60.0,
              executor: Executor | None = None, resume: bool = False, progress: bool = True,
              on_run: Callable[[dict[str, Any]], None] | None = None,
              tensorboard: str | os.PathLike | None = None) -> ReproductionResult:
    """Run every variant of ``config`` ``config.runs`` times and write the outputs into ``out``.

    Parameters
    ----------
    config : ReproduceConfig, optional
        Default the paper's settings (``monotone`` and ``online``, 20 runs ×
        600 s, seed 0).
    out : path
        Output directory (created).
    workers : int, optional
        Local worker processes (default one per CPU core).
    scheduler : str, optional
        Address of a Dask scheduler, ``tcp://HOST:PORT``, to run on its cluster.
    scheduler_timeout : float
        Seconds to wait for the scheduler (5).
    worker_timeout : float
        Seconds to wait for the Dask cluster to have at least one worker (60);
        progress is printed meanwhile, and the call fails after it.
    executor : concurrent.futures.Executor, optional
        Use this executor instead (it is not shut down); excludes ``workers``
        and ``scheduler``.
    resume : bool
        Keep the runs already in ``out`` (whose ``config.json`` must equal
        ``config``, variants included) and compute only the missing ones. Without it, ``out`` must
        not hold results yet.
    progress : bool
        Show a progress bar on a terminal (never when stderr is not one).
    on_run : callable, optional
        Called with each run record right after it has been written.
    tensorboard : path, optional
        Also write every run as TensorBoard scalars into
        ``tensorboard/VARIANT/run-NNN`` (needs ``lqrl[tensorboard]``): on the local
        process pool each worker writes its run while it goes on, as ``lqrl train
        --tensorboard`` does; with ``scheduler`` or ``executor`` (workers whose
        files may not be this machine's) each run is written here from its record
        when it has finished. With ``resume``, kept runs whose folders do not show
        all their snapshots are written from their records. The results are the
        same with or without it.

    Returns
    -------
    ReproductionResult

    Raises
    ------
    ResultsError
        ``out`` holds results (without ``resume``) or results of another
        configuration (with it; the message names the differing settings,
        e.g. other variants).
    InvalidParameterError, DependencyError
        Bad ``workers``, unreachable scheduler, missing Dask (or tensorboardX with
        ``tensorboard``).
    """
    t0 = time.perf_counter()
    config = config or ReproduceConfig()
    # an FMU path relative to this folder, made absolute for workers elsewhere
    config = replace(config, plant=resolve_spec(config.plant))
    if executor is not None and (workers is not None or scheduler is not None):
        raise fail("executor", "no workers or scheduler alongside an executor",
                   f"workers={workers}, scheduler={scheduler}")
    if not isinstance(out, (str, os.PathLike)) or not str(os.fspath(out)).strip():
        raise fail("out", "a directory for the results (the current folder is never used "
                   "implicitly)", out)
    check_positive("scheduler_timeout", scheduler_timeout)
    check_positive("worker_timeout", worker_timeout)
    if tensorboard is not None and (not isinstance(tensorboard, (str, os.PathLike))
                                    or not str(os.fspath(tensorboard)).strip()):
        raise fail("tensorboard", "a folder for the TensorBoard event files", tensorboard)
    store = ResultsStore(out)
    store.check(config, resume)
    _check_plant(config.plant, config.problem)
    board = None if tensorboard is None else _TensorBoardRuns(tensorboard, config)
    done = store.completed(config) if resume else set()
    kept = store.load_runs(config, done)   # every kept record is checked before anything is written
    seeds = run_seeds(config.seed, config.runs, config.variants)
    pending = [RunTask.make(config, alg, i, seeds[(alg, i)])
               for alg in config.variants for i in range(config.runs)
               if (alg, i) not in done]
    if executor is not None:
        opened = _given(executor)
    elif pending:
        opened = open_executor(workers, scheduler, scheduler_timeout=scheduler_timeout,
                               worker_timeout=worker_timeout, plant=config.plant,
                               max_tasks=len(pending))
    else:
        opened = nullcontext((None, {"executor": None, "workers": 0}))
    version = config.to_dict()["lqrl_version"]
    with opened as (ex, info):
        store.write_config(config)
        if board is not None:
            board.complete(kept)
        # the local pool's workers write on this file system; a cluster's may not
        local = info.get("executor") == "local process pool"
        if pending:
            total = config.total_runs
            bar = tqdm(total=total, initial=total - len(pending), unit="run", desc="reproduce",
                       disable=None if progress else True, file=sys.stderr, smoothing=0.1)

            def finished(record: dict[str, Any]) -> None:
                if record.get("lqrl_version") != version:
                    raise ResultsError(f"worker: expected lqrl {version}, got a run computed "
                                       f"by lqrl {record.get('lqrl_version')} (install the same "
                                       "lqrl on every worker)")
                store.write_run(record)
                bar.update(1)
                if board is not None and not local:
                    board.write(record)
                if on_run is not None:
                    on_run(record)

            # a cluster's workers may not have the FMU file: it goes with the runs
            fmu = None if local else fmu_payload(config.plant)
            live = None if board is None or not local else str(board.logdir)
            try:
                execute(ex, pending, finished, fmu, tensorboard=live)
            finally:
                bar.close()
    records = store.load_runs(config)
    execution = {**info, "runs_computed": len(pending), "runs_loaded": len(done)}
    summary = write_outputs(out, config, records, total_wall_time_s=time.perf_counter() - t0,
                            execution=execution)
    return ReproductionResult(Path(out), summary, len(pending), len(done))
