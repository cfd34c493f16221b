"""One learning experiment with the paper's settings, and its files on disk.

:class:`TrainConfig` is the frozen configuration of ``lqrl train``; the CLI
mirrors its fields one-to-one. :func:`run_experiment` learns, evaluates the
snapshots and returns everything; :func:`write_run` writes ``curve.csv``,
``policy.npz`` and ``run.json`` into a directory.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import functools
import hashlib
import io
import json
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lqrl._validation import check_int, check_positive, fail
from lqrl.io.atomic import atomic_write_text, temporary_pid
from lqrl.io.config_dict import ConfigDict
from lqrl.io.folders import check_output_name
from lqrl.learning.config import LSPIConfig
from lqrl.problems.record import ProblemRecord
from lqrl.redesign.config import RedesignConfig
from lqrl.watch.base import RunWatcher, learner_step, replay

if TYPE_CHECKING:     # the learners, the plants and the scorer are imported where used
    from lqrl.io.checkpoint import LearnerState
    from lqrl.learning.results import LearningResult
    from lqrl.plants.base import Plant
    from lqrl.problems.problem import Problem

__all__ = ["ALGORITHMS", "CURVE_COLUMNS", "MAX_STEPS", "QP_FIELDS", "RUN_JSON_FIELDS",
           "TIMING_FIELDS", "ExperimentResult", "TrainConfig", "check_duration",
           "make_learner", "package_versions", "plant_identity", "remove_stale_temporaries",
           "run_experiment", "write_run"]

#: Most sampling periods one run may last (a duration beyond it is refused before
#: anything is allocated or written): 10^9 steps are 58 days at the DC motor's 5 ms.
MAX_STEPS: int = 10**9

#: Where :class:`TrainConfig` can score the snapshots.
SCORE_ON: tuple[str, ...] = ("auto", "model", "plant", "both")

#: Algorithm names accepted by :class:`TrainConfig`: Algorithm 2, Algorithm 1, and the
#: guarded LQR redesign of :mod:`lqrl.redesign`, alone or followed by the
#: learned monotone correction.
ALGORITHMS: tuple[str, ...] = ("monotone", "online", "redesign", "redesign+rbf")


#: The columns of ``curve.csv`` in their order, and what each holds (:func:`write_run`;
#: the documentation's table is generated from this and from a file the writer wrote).
CURVE_COLUMNS: dict[str, str] = {
    "time_s": "simulated time of the snapshot (s): 0, every `snapshot_interval` (5 s), "
              "and the final time if the duration is not a multiple of it",
    "score": "mean discounted return of the snapshot's policy from the problem's score "
             "states on the problem's model, learning and exploration off, truncated within "
             "`eval_tol` (higher is better); absent with `score_on=\"plant\"`",
    "score_plant": "the same on the plant learned on; only when scored there (`--score-on "
                   "plant` or `both`, or `auto` with a plant other than the model)",
}

#: The keys of ``run.json`` and what each holds (:func:`write_run`).
RUN_JSON_FIELDS: dict[str, str] = {
    "config": "the run's configuration (`TrainConfig.to_dict`): `algorithm`, `duration`, "
              "`seed`, `lspi` with every learner setting, `eval_tol`, `asynchronous`, `pace`, "
              "`problem`, `plant`, `score_on`",
    "algorithm": "`monotone`, `online`, `redesign` or `redesign+rbf`",
    "problem": "the problem the run learned on (`Problem.record`): `name`, `dt`, the state and "
               "input boxes, names and units, from which `lqrl export` takes them",
    "seed": "the seed used (an integer, or the `entropy` and `spawn_key` of a spawned "
            "SeedSequence)",
    "wall_time_s": "wall-clock time of the learning (s)",
    "eval_time_s": "wall-clock time of scoring the snapshots (s)",
    "n_steps": "transitions simulated (duration / dt)",
    "n_improvements": "policy improvements made",
    "final_score": "the last snapshot's score on the model (None when not scored there)",
    "final_score_plant": "the last snapshot's score on the plant (None when not scored there)",
    "versions": "Python and the versions of lqrl and the packages it relies on",
    "timing": "asynchronous and paced runs only: improvement lags and step latencies "
              "(the keys below)",
    "qp": "monotone only: the improvement QPs (the keys below)",
    "delta_mon": "monotone only: the monotonicity directions used, one row per input",
}

#: The keys of ``run.json``'s ``qp`` (:meth:`lqrl.learning.monotone_fit.QPStats.summary`).
QP_FIELDS: dict[str, str] = {
    "median_ms": "median QP solve time (ms)",
    "p99_ms": "99th percentile of the QP solve times (ms)",
    "max_ms": "largest QP solve time (ms)",
    "failures": "QPs that failed (the previous policy was kept)",
    "cold_restarts": "QPs solved only on a fresh solver instance",
    "reused": "QPs solved on the previous active set without calling the solver",
    "count": "QPs timed",
}

#: The keys of ``run.json``'s ``timing`` (:meth:`lqrl.learning.results.TimingReport.to_dict`).
TIMING_FIELDS: dict[str, str] = {
    "improvements_published": "improvements published (one lag each)",
    "lag_steps_median": "median steps from the last transition an improvement used to the "
                        "first step acting with it",
    "lag_steps_max": "largest such lag (steps)",
    "deadline_misses": "paced runs: steps whose work finished after the next sampling "
                       "instant (None unpaced)",
    "worst_step_latency_ms": "paced runs: largest time from a sampling instant to the end of "
                             "its step's work (ms; None unpaced)",
    "p99_step_latency_ms": "paced runs: 99th percentile of that latency (ms; None unpaced)",
    "merged_blocks": "blocks that arrived while the worker was busy and were merged into a "
                     "later improvement",
}


@dataclass(frozen=True)
class TrainConfig(ConfigDict):
    """Configuration of one learning experiment (``lqrl train``).

    Attributes
    ----------
    algorithm : {"monotone", "online", "redesign", "redesign+rbf"}
        Algorithm 2 (monotone policies), Algorithm 1 (original online LSPI), or
        the LQR redesigned from the run's transitions and published only when
        the guard's rollouts on the plant say it beats the model's LQR, alone
        or followed by the learned monotone correction of the published gain
        (:class:`lqrl.redesign.LQRRedesign`).
    duration : float
        Simulated learning time (s); 600 in the paper.
    seed : int
        Seed of all randomness of the run.
    lspi : LSPIConfig
        The learner's settings (the paper's by default).
    eval_tol : float
        Truncation tolerance of the score (0.1).
    asynchronous : bool
        Improve on a worker thread while the control loop acts (not
        bit-for-bit reproducible; see :mod:`lqrl.learning.asynchronous`).
    pace : float or None
        Pace the control loop at this multiple of real time (1.0 = one step
        per sampling period of wall clock); implies ``asynchronous``.
    problem : str
        Name of the problem: a benchmark's (:mod:`lqrl.problems.registry`), used when
        no :class:`~lqrl.problems.problem.Problem` is passed to :func:`run_experiment`;
        for a problem passed there, :func:`run_experiment` records that problem's name.
    plant : str
        The plant spec it was learned on (``problem``: the problem's own plant,
        ``linear``: its linear model, or ``fmu:PATH``; see
        :mod:`lqrl.plants.spec`), recorded for reports and resume.
    redesign : RedesignConfig
        Settings of the ``redesign`` algorithms (identification, friction term,
        guard); its ``correction`` is set by the algorithm's name.
    score_on : {"auto", "model", "plant", "both"}
        Where the snapshots are scored: on the problem's own dynamics
        (``model``), on the plant learned on (``plant``), or both; ``auto``
        scores on both when the plant is another system than the problem's
        own (an FMU, a user plant), else on the model.
    """

    algorithm: str = "monotone"
    duration: float = 600.0
    seed: int = 0
    lspi: LSPIConfig = field(default_factory=LSPIConfig)
    eval_tol: float = 0.1
    asynchronous: bool = False
    pace: float | None = None
    problem: str = "dc_motor"
    plant: str = "problem"
    score_on: str = "auto"
    redesign: RedesignConfig = field(default_factory=RedesignConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.lspi, LSPIConfig):
            raise fail("lspi", "an LSPIConfig", type(self.lspi).__name__)
        if not isinstance(self.redesign, RedesignConfig):
            raise fail("redesign", "a RedesignConfig", type(self.redesign).__name__)
        if self.algorithm not in ALGORITHMS:
            raise fail("algorithm", f"one of {list(ALGORITHMS)}", self.algorithm)
        check_duration("duration", self.duration, self.problem)
        check_int("seed", self.seed, 0)
        if self.score_on not in SCORE_ON:
            raise fail("score_on", f"one of {list(SCORE_ON)}", self.score_on)
        if not isinstance(self.asynchronous, bool):
            raise fail("asynchronous", "True or False", self.asynchronous)
        check_positive("eval_tol", self.eval_tol)
        if self.pace is not None:
            check_positive("pace", self.pace)
        if not isinstance(self.problem, str) or not self.problem:
            raise fail("problem", "the name of a benchmark problem", self.problem)
        if not isinstance(self.plant, str) or not self.plant:
            raise fail("plant", "a plant spec ('problem', 'linear' or 'fmu:PATH')", self.plant)
        if self.duration < self.lspi.trial_length:
            raise fail("duration", f"at least one trial ({self.lspi.trial_length} s)",
                       self.duration)


@dataclass
class ExperimentResult:
    """A learning run together with its evaluated learning curve.

    ``seed`` records the randomness actually used: ``config.seed``, or the
    ``entropy`` and ``spawn_key`` of the SeedSequence given to
    :func:`run_experiment`. ``scores`` are on the problem's own dynamics
    (None when scored on the plant only), ``scores_plant`` on the plant
    learned on (None when not scored there). ``problem`` is the record of the
    problem the run learned on (its name, box, names, units and ``dt``), which
    ``run.json`` stores and exports read back.
    """

    config: TrainConfig
    learning: LearningResult
    times: np.ndarray
    scores: np.ndarray
    eval_time_s: float
    seed: int | dict[str, Any] = 0
    scores_plant: np.ndarray | None = None
    problem: ProblemRecord | None = None

    @property
    def final_score(self) -> float:
        """The last snapshot's score: on the model if scored there, else on the plant."""
        s = self.scores if self.scores is not None else self.scores_plant
        return float(s[-1])


@functools.cache
def _problem_dt(name: str) -> float | None:
    """The sampling period of the registered problem ``name`` (None: not registered)."""
    from lqrl.problems.registry import get_entry, problem_names  # the registry imports learners

    return float(get_entry(name).problem().dt) if name in problem_names() else None


def check_duration(name: str, duration: Any, problem: str | None = None,
                   dt: float | None = None) -> float:
    """A finite positive duration of at most :data:`MAX_STEPS` sampling periods.

    ``dt`` is the sampling period, by default that of the registered problem
    named ``problem`` (without either, only finiteness and sign are checked).
    """
    value = check_positive(name, duration)
    if dt is None and isinstance(problem, str):
        dt = _problem_dt(problem)
    if dt is not None and value / dt > MAX_STEPS:
        raise fail(name, f"at most {MAX_STEPS:.0e} sampling periods ({MAX_STEPS * dt:g} s "
                   f"at dt = {dt:g} s)", duration)
    return value


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def plant_identity(spec: str) -> dict[str, Any]:
    """What identifies the plant of ``spec``: the spec itself with the FMU path made
    absolute (every option and parameter included) and the SHA-256 of the FMU file
    (None for ``problem`` and ``linear``).

    A run resumed or continued with another plant is refused by comparing these.

    Raises
    ------
    InvalidParameterError
        The FMU file cannot be read.
    """
    from lqrl.plants.spec import OWN_SPECS, parse_fmu_spec, resolve_spec

    spec = resolve_spec(spec)
    if spec in OWN_SPECS:
        return {"spec": spec, "sha256": None}
    path = Path(parse_fmu_spec(spec)[0])
    try:
        digest = _file_sha256(path)
    except OSError as exc:
        raise fail("plant", "a readable FMU file", f"{str(path)!r} ({exc.strerror})") from exc
    return {"spec": spec, "sha256": digest}


def remove_stale_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Delete the hidden temporary files (``.NAME.PID~RANDOM.tmp``, :mod:`lqrl.io.atomic`)
    that a process killed while writing left in ``folder``; returns them.

    Only files of processes that no longer exist are removed: a file of a live
    process may be a write in progress.
    """
    removed = []
    for path in Path(folder).glob(".*.tmp"):
        pid = temporary_pid(path)
        if pid is None or _alive(pid):
            continue
        with contextlib.suppress(OSError):
            path.unlink()
            removed.append(path)
    return removed


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def make_learner(algorithm: str, problem: Problem, lspi: LSPIConfig,
                 plant: Plant | None = None, redesign: RedesignConfig | None = None) -> Any:
    """The learner for ``algorithm`` (one of :data:`ALGORITHMS`); ``redesign`` holds
    the settings of the ``redesign`` algorithms."""
    if algorithm in ("redesign", "redesign+rbf"):
        from lqrl.redesign.learner import LQRRedesign

        settings = dataclasses.replace(redesign or RedesignConfig(),
                                       correction=algorithm != "redesign")
        return LQRRedesign(problem, lspi, settings, plant=plant)
    from lqrl.learning.algorithms import MonotoneOnlineLSPI, OnlineLSPI

    if algorithm == "monotone":
        return MonotoneOnlineLSPI(problem, lspi, plant=plant)
    if algorithm == "online":
        return OnlineLSPI(problem, lspi, plant=plant)
    raise fail("algorithm", f"one of {list(ALGORITHMS)}", algorithm)


def run_experiment(config: TrainConfig, problem: Problem | None = None,
                   plant: Plant | None = None,
                   seed: int | np.random.SeedSequence | None = None,
                   callback: Any = None,
                   checkpoint: str | os.PathLike | None = None,
                   checkpoint_every: float | None = None,
                   resume: LearnerState | None = None,
                   meta: dict[str, Any] | None = None,
                   progress: bool = False,
                   watcher: RunWatcher | None = None,
                   eval_plant: str | Callable[[], Plant] | None = None,
                   workers: int = 1) -> ExperimentResult:
    """Learn with ``config`` and score every snapshot.

    Parameters
    ----------
    config : TrainConfig
    problem : Problem, optional
        Default the registered problem named ``config.problem``. A problem given
        here is what the result records: ``config.problem`` becomes its name and
        :attr:`ExperimentResult.problem` its record.
    plant : Plant, optional
        The system to learn on (default a linear plant of ``problem``).
    seed : int or SeedSequence, optional
        Overrides ``config.seed`` as the source of randomness (used by
        ``lqrl reproduce`` to hand each run its own spawned sequence).
    callback : BaseCallback, list or callable, optional
        The run's callback (:mod:`lqrl.learning.callbacks`; a plain
        ``callback(steps_done, n_steps)`` drives a progress bar), see
        :meth:`lqrl.learning.loop.OnlineLearner.learn`.
    checkpoint : path, optional
        Write the run's state to this file (atomically) every
        ``checkpoint_every`` simulated seconds (a
        :class:`~lqrl.learning.callbacks.CheckpointCallback` after ``callback``).
    checkpoint_every : float, optional
    resume : LearnerState, optional
        Continue from a checkpoint (see :mod:`lqrl.io.checkpoint`).
    meta : dict, optional
        Stored in each checkpoint next to the configuration (e.g. the problem
        name and plant spec a command line needs to resume).
    progress : bool
        Show a progress bar while scoring on the plant.
    watcher : RunWatcher, optional
        Told of the run's events (:mod:`lqrl.watch`, e.g. a
        :class:`~lqrl.watch.tensorboard.TensorBoardWriter`) while the run goes
        on (a :class:`~lqrl.watch.callbacks.WatcherCallback`): the LQR
        references at the start, each snapshot's score on the model and ε, each
        improvement's QP time and, where a second instance of the plant can be
        built (``eval_plant``, or the FMU spec ``config.plant``), each
        snapshot's score on the plant; what was not reported live (the plant
        scores without such an instance, the snapshots before a resume) when
        the run ends.
    eval_plant : str or callable, optional
        Where the watcher's live plant scores come from: a plant spec or a
        factory of a new instance of the plant learned on (the run's own
        instance is busy). Default: ``config.plant`` when it names an FMU.
    workers : int
        Processes scoring the snapshots on a plant stepped in Python
        (:func:`lqrl.evaluation.scoring.learning_curve`'s ``workers``); the scores
        are the same for any number. Checked before the run starts.
    """
    from lqrl._validation import check_int
    from lqrl.evaluation.scoring import learning_curve
    from lqrl.learning.callbacks import CheckpointCallback
    from lqrl.problems.problem import Problem

    if problem is None:
        from lqrl.problems.registry import get_problem

        problem = get_problem(config.problem)
    elif not isinstance(problem, Problem):
        raise fail("problem", "an lqrl.Problem or None", type(problem).__name__)
    elif problem.name != config.problem:
        config = dataclasses.replace(config, problem=problem.name)
    workers = check_int("workers", workers, 1)
    learner = make_learner(config.algorithm, problem, config.lspi, plant, config.redesign)
    source = config.seed if seed is None else np.random.default_rng(seed)
    events: list[Any] = [] if callback is None else [callback]
    if checkpoint is not None:
        info = {"config": config.to_dict(), **(meta or {})}
        events.append(CheckpointCallback(checkpoint, checkpoint_every, meta=info))
        checkpoint_every = None                  # said by the callback
    on_model, on_plant = score_targets(config, problem, plant)
    live = None
    if watcher is not None:
        live = _watcher_callback(watcher, config, plant, on_model, on_plant, eval_plant)
        events.insert(0, live)
    if on_plant and workers > 1:
        from lqrl.evaluation.pool import prepare_workers

        prepare_workers()       # boots while the run learns; the scoring's workers fork from it
    try:
        learning = learner.learn(config.duration, seed=source, callback=events,
                                 asynchronous=config.asynchronous, pace=config.pace,
                                 checkpoint_every=checkpoint_every, resume=resume)
    except BaseException:
        if watcher is not None:
            watcher.on_end()             # what was written so far stays readable
        raise
    t0 = time.perf_counter()
    times, scores = learning_curve(problem, learning, tol=config.eval_tol) if on_model else (
        learning.times.copy(), None)
    scores_plant = learning_curve(problem, learning, tol=config.eval_tol, plant=plant,
                                  progress=progress, workers=workers)[1] if on_plant else None
    if isinstance(seed, np.random.SeedSequence):
        used: int | dict[str, Any] = {"entropy": seed.entropy, "spawn_key": list(seed.spawn_key)}
    else:
        used = config.seed if seed is None else int(seed)
    result = ExperimentResult(config, learning, times, scores, time.perf_counter() - t0, used,
                              scores_plant, problem.record())
    if live is not None:
        _report_end(live, result, problem, plant)
    return result


def _watcher_callback(watcher: RunWatcher, config: TrainConfig, plant: Plant | None,
                      on_model: bool, on_plant: bool,
                      eval_plant: str | Callable[[], Plant] | None) -> Any:
    """The callback telling ``watcher`` of the run live: model scores where the run
    is scored on the model, plant scores where it is scored on a plant that can be
    built a second time (the model itself when the run's plant is the problem's)."""
    from lqrl.plants.spec import OWN_SPECS
    from lqrl.watch.callbacks import EvalCallback, WatcherCallback

    tol = config.eval_tol
    on = None
    if on_plant:
        if plant is None:                   # "plant" scores of the problem's own plant
            on = EvalCallback(None, tol=tol)
        elif eval_plant is not None:
            on = EvalCallback(eval_plant, tol=tol)
        elif config.plant not in OWN_SPECS:
            on = EvalCallback(config.plant, tol=tol)
    return WatcherCallback(watcher, model=on_model, plant=on, tol=tol,
                           description=json.dumps(config.to_dict()), close=False)


def _report_end(live: Any, result: ExperimentResult, problem: Problem,
                plant: Plant | None) -> None:
    """Tell the watcher of ``live`` (a WatcherCallback) what it could not be told while
    the run went on -- the snapshots before a resume, the plant scores (with the
    LQR's plant score) when no second plant instance was scored live, the QP times
    of the improvements before a resume -- from the same scores as ``curve.csv``;
    then end it."""
    watcher, lr = live.watcher, result.learning
    plant_live = None if live.plant_eval is None else set(live.plant_eval.steps)
    if result.scores_plant is not None and plant_live is None:
        from lqrl.evaluation.scoring import lqr_score

        watcher.on_reference("lqr_plant", lqr_score(problem, result.config.eval_tol, plant))
    replay(watcher, dt=learner_step(problem.dt, lr.config),
           config=lr.config, times=result.times, scores=result.scores,
           scores_plant=result.scores_plant, qp_ms=lr.qp_solve_ms,
           n_improvements=lr.n_improvements, reported=live.reported,
           model_reported=set() if live.model is None else set(live.model.steps),
           plant_reported=plant_live or set(), improvements_reported=live.improvements)
    watcher.on_end()


def score_targets(config: TrainConfig, problem: Problem,
                  plant: Plant | None) -> tuple[bool, bool]:
    """``(on the model, on the plant)`` for ``config.score_on`` and the plant learned on
    (None: the problem's own plant, which is then what "plant" scores are on)."""
    from lqrl.plants.linear import LinearPlant

    differs = plant is not None and not (isinstance(plant, LinearPlant)
                                         and plant.is_model_of(problem))
    if config.score_on == "auto":
        return True, differs
    return config.score_on in ("model", "both"), config.score_on in ("plant", "both")


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages lqrl relies on."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for name in ("lqrl", "numpy", "scipy", "control", "casadi", "matplotlib", "fmpy", "numba"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out


def write_run(result: ExperimentResult, out: str | os.PathLike) -> Path:
    """Write ``curve.csv``, ``policy.npz`` and ``run.json`` into ``out``.

    Every file is written atomically and ``run.json`` last, so a folder with a
    ``run.json`` is complete. ``curve.csv`` has the header ``time_s,score`` (and a ``score_plant``
    column when scored on the plant; only that one with ``score_on="plant"``);
    ``policy.npz`` is the final policy (:meth:`lqrl.policies.Policy.save`); ``run.json`` holds the
    configuration, the ``problem`` learned on (:class:`~lqrl.problems.problem.ProblemRecord`:
    name, ``dt``, boxes, names and units of the states and inputs), ``seed``, ``wall_time_s``,
    ``n_improvements`` and, for the monotone algorithm, the QP figures ``qp``
    (``median_ms``, ``p99_ms``, ``max_ms``, ``failures``).

    A ``run.json`` already in ``out`` is removed first, and if a write fails
    (a full disk, a read-only folder) the files this call wrote are removed
    again before the error propagates, so ``out`` never holds a ``run.json``
    beside files of another run, nor a half-written file.
    """
    out = check_output_name(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "run.json").unlink(missing_ok=True)     # from here on, ``out`` is incomplete
    written: list[Path] = []
    try:
        _write_files(result, out, written)
    except BaseException:
        for path in written:
            path.unlink(missing_ok=True)
        raise
    return out


def _write_files(result: ExperimentResult, out: Path, written: list[Path]) -> None:
    lr = result.learning
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    columns = {"score": result.scores, "score_plant": result.scores_plant}
    columns = {k: v for k, v in columns.items() if v is not None}
    w.writerow(["time_s", *columns])
    for i, t in enumerate(result.times):
        w.writerow([f"{t:.6g}", *(repr(float(v[i])) for v in columns.values())])
    written.append(out / "curve.csv")
    atomic_write_text(out / "curve.csv", buf.getvalue())
    written.append(out / "policy.npz")
    lr.policy(-1).save(out / "policy.npz")
    info: dict[str, Any] = {
        "config": result.config.to_dict(),
        **({} if result.problem is None else {"problem": result.problem.to_dict()}),
        "algorithm": lr.algorithm,
        "seed": result.seed,
        "wall_time_s": lr.wall_time_s,
        "eval_time_s": result.eval_time_s,
        "n_steps": lr.n_steps,
        "n_improvements": lr.n_improvements,
        "final_score": None if result.scores is None else float(result.scores[-1]),
        "final_score_plant": (None if result.scores_plant is None
                              else float(result.scores_plant[-1])),
        "versions": package_versions(),
    }
    if lr.timing is not None:
        info["timing"] = lr.timing.to_dict()
    if lr.qp:
        info["qp"] = lr.qp
    if lr.delta_mon is not None:
        info["delta_mon"] = np.asarray(lr.delta_mon).tolist()
    summary = getattr(lr, "summary", None)
    if callable(summary):                      # the redesign and guard of a redesign run
        info["redesign"] = summary()
    written.append(out / "run.json")
    atomic_write_text(out / "run.json", json.dumps(info, indent=2) + "\n")   # last: complete
