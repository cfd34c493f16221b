"""``lqrl train``: one learning experiment with the paper's settings (and a benchmark
problem's recommended RBF grid)."""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from lqrl.cli.failures import RunFailedError
from lqrl.cli.options import add_config_options, config_from_args
from lqrl.errors import InvalidParameterError, ResultsError
from lqrl.io.folders import check_output_folder, check_output_name
from lqrl.learning.config import LSPIConfig
from lqrl.problems.registry import DEFAULT_PROBLEM, get_entry, problem_names
from lqrl.redesign.config import RedesignConfig
from lqrl.training import (
    ALGORITHMS,
    SCORE_ON,
    ExperimentResult,
    TrainConfig,
    make_learner,
    plant_identity,
    remove_stale_temporaries,
    run_experiment,
    write_run,
)

if TYPE_CHECKING:
    from lqrl.io.checkpoint import LearnerState

CHECKPOINT = "checkpoint.npz"


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser("train", help="one learning run: writes curve.csv, policy.npz, run.json",
                       description="Learn on a benchmark problem (the DC motor by default) with "
                       "online LSPI (online) or online LSPI with monotone policies (monotone), "
                       "then score every 5-s snapshot.")
    p.add_argument("--problem", choices=problem_names(), default=DEFAULT_PROBLEM,
                   help=f"benchmark problem (default {DEFAULT_PROBLEM}); its recommended RBF "
                   "grid is used (see docs/problems.md)")
    p.add_argument("--algorithm", choices=ALGORITHMS, default="monotone")
    p.add_argument("--duration", type=float, default=600.0,
                   help="simulated learning time in seconds (default 600)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", default="results/train", help="output directory")
    p.add_argument("--plant", default="problem",
                   help="system to learn on: 'problem' (default: the problem's own plant), "
                   "'linear' (its linear model) or 'fmu:PATH[?name=value&...]' (see docs/fmu.md)")
    p.add_argument("--score-on", choices=SCORE_ON, default="auto",
                   help="score the snapshots on the problem's model, on the plant learned on, "
                   "or both (auto, the default: both when --plant is not the model)")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="processes scoring the snapshots on a plant stepped in Python, e.g. "
                   "an FMU integrated by CVode (default 1); the scores are the same for any N")
    p.add_argument("--async", dest="asynchronous", action="store_true",
                   help="improve the policy on a worker thread while the control loop acts")
    p.add_argument("--realtime", action="store_true",
                   help="pace the loop at one step per sampling period of wall clock "
                   "(implies --async); reports deadline misses and the worst step latency")
    p.add_argument("--pace", type=float, default=None,
                   help="like --realtime at PACE x real time (e.g. 10)")
    p.add_argument("--checkpoint-every", type=float, default=None, metavar="S",
                   help=f"write the run's state to OUT/{CHECKPOINT} every S simulated seconds")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help=f"continue the run checkpointed in DIR/{CHECKPOINT} with its settings "
                   "(other options are ignored) and write the results into DIR")
    p.add_argument("--tensorboard", default=None, metavar="DIR",
                   help="write the run as TensorBoard scalars into DIR while it goes on: each "
                   "snapshot's score on the model and the plant, epsilon, the QP times, the "
                   "LQR reference (needs pip install \"lqrl[tensorboard]\"); watch with "
                   "tensorboard --logdir DIR")
    add_config_options(p, LSPIConfig, title="learner settings (default: the problem's "
                       "recommended ones, the paper's for the DC motor)")
    add_config_options(p, RedesignConfig, exclude=("correction",),
                       title="redesign settings (--algorithm redesign, redesign+rbf; see "
                       "docs/lqr-redesign.md)")
    p.set_defaults(run=run)


def _resume_settings(folder: Path) -> tuple[LearnerState, TrainConfig, float | None]:
    """The checkpoint in ``folder``, its configuration and checkpoint interval, refusing
    a stale checkpoint (older than a finished run beside it) and a changed plant."""
    from lqrl.io.checkpoint import load_state

    path = folder / CHECKPOINT
    remove_stale_temporaries(folder)        # of the killed run
    resume = load_state(path)
    finished = folder / "run.json"
    if finished.is_file() and finished.stat().st_mtime_ns >= path.stat().st_mtime_ns:
        raise ResultsError(f"resume: expected a checkpoint newer than the finished run beside "
                           f"it, got {str(path)!r}, older than {str(finished)!r} (resuming "
                           "would replace that run; delete the checkpoint)")
    settings = resume.meta.get("config")
    if not isinstance(settings, dict):
        raise ResultsError(f"checkpoint: meta.config in {str(path)!r}: expected the run's "
                           f"configuration, got {settings!r}")
    try:
        config = TrainConfig.from_dict(settings)
    except (InvalidParameterError, TypeError) as exc:
        raise ResultsError(f"checkpoint: meta.config in {str(path)!r}: expected a valid "
                           f"configuration, got one where {exc}") from exc
    stored = resume.meta.get("plant")
    if isinstance(stored, dict) and stored.get("spec") == config.plant:
        now = plant_identity(config.plant)
        if now["sha256"] != stored.get("sha256"):
            raise ResultsError(f"resume: expected the plant the run was checkpointed with, got "
                               f"another file at {config.plant!r} (sha256 {now['sha256']}, "
                               f"checkpoint {stored.get('sha256')})")
    every = resume.meta.get("checkpoint_every")
    return resume, config, every


def check_writable(out: Path) -> None:
    """Create ``out`` and a probe file in it (then delete it), and refuse it unless it is
    new, empty or a previous run's (:mod:`lqrl.io.folders`), before any learning."""
    probe = out / f".lqrl-probe.{os.getpid()}"
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"")
        probe.unlink()
        remove_stale_temporaries(out)
    except OSError as exc:
        with contextlib.suppress(OSError):
            probe.unlink(missing_ok=True)
        raise InvalidParameterError(f"out: expected a writable directory, got {str(out)!r} "
                                    f"({exc.strerror})") from exc
    check_output_folder(out, ("run.json", CHECKPOINT), what="'lqrl train' run")


def _save(result: ExperimentResult, out: Path) -> Path:
    """:func:`write_run` into ``out``; if that fails, into a new temporary folder, and
    raise an error saying where the results are."""
    try:
        return write_run(result, out)
    except OSError as exc:
        reason = f"{exc.strerror or exc}"
        try:
            rescue = write_run(result, tempfile.mkdtemp(prefix="lqrl-train-"))
        except OSError as again:
            raise RunFailedError(f"out: could not write the results into {str(out)!r} "
                                 f"({reason}) nor into a temporary folder ({again.strerror}); "
                                 "they are lost") from exc
        raise RunFailedError(f"out: could not write the results into {str(out)!r} ({reason}); "
                             f"they were written to {str(rescue)!r} instead") from exc


def run(args: argparse.Namespace) -> int:
    """Execute ``lqrl train``."""
    from tqdm import tqdm

    from lqrl._validation import check_int
    from lqrl.plants.spec import other_plant, resolve_spec

    workers = check_int("workers", args.workers, 1)
    resume = None
    if args.resume is not None:
        out = Path(args.resume)
        resume, config, every = _resume_settings(out)
    else:
        pace = 1.0 if args.realtime and args.pace is None else args.pace
        lspi = config_from_args(get_entry(args.problem).recommended_config(), args)
        # the FMU path made absolute: a checkpoint resumes the same from any folder
        config = TrainConfig(algorithm=args.algorithm, duration=args.duration, seed=args.seed,
                             lspi=lspi, redesign=config_from_args(RedesignConfig(), args),
                             asynchronous=args.asynchronous, pace=pace,
                             problem=args.problem, plant=resolve_spec(args.plant),
                             score_on=args.score_on)
        out, every = check_output_name(args.out), args.checkpoint_every
    problem = get_entry(config.problem).problem()
    learner = make_learner(config.algorithm, problem, config.lspi, redesign=config.redesign)
    learner.validate_run(config.duration, asynchronous=config.asynchronous, pace=config.pace,
                         checkpoint=(lambda state: None) if every is not None else None,
                         checkpoint_every=every, resume=resume)
    size = learner.run_size(config.duration)
    identity = plant_identity(config.plant) if every is not None else None
    plant = other_plant(config.plant, problem)
    try:
        check_writable(out)
    except InvalidParameterError:
        if plant is not None:
            plant.close()
        raise
    watcher = None
    if args.tensorboard is not None:
        from lqrl.watch.tensorboard import TensorBoardWriter

        try:
            watcher = TensorBoardWriter(args.tensorboard)
        except BaseException:
            if plant is not None:
                plant.close()
            raise
    print(f"{config.problem}, {config.algorithm}: {size.describe()}", file=sys.stderr)
    bar = tqdm(total=round(config.duration), unit="sim-s", desc=f"train {config.algorithm}",
               disable=None, leave=False)

    def progress(done: int, total: int) -> None:
        bar.update(round(done * problem.dt) - bar.n)

    try:
        result = run_experiment(
            config, problem, plant, callback=progress,
            checkpoint=out / CHECKPOINT if every is not None else None,
            checkpoint_every=every, resume=resume,
            meta={"checkpoint_every": every, "plant": identity},
            progress=sys.stderr.isatty(), watcher=watcher, workers=workers)
    finally:
        bar.close()
        if plant is not None:
            plant.close()
    out = _save(result, out)
    # the run is complete: a checkpoint of it would only let --resume replace it later
    (out / CHECKPOINT).unlink(missing_ok=True)
    lr = result.learning
    where = ("" if result.scores_plant is None else
             f" (on the plant {result.scores_plant[-1]:.2f})" if result.scores is not None
             else " on the plant")
    msg = (f"{config.algorithm}: final score {result.final_score:.2f}{where} after "
           f"{config.duration:g} s simulated, wall {lr.wall_time_s:.1f} s, "
           f"{lr.n_improvements} improvements")
    if lr.qp:
        msg += (f"; QP median {lr.qp['median_ms']:.2f} ms, p99 {lr.qp['p99_ms']:.2f} ms, "
                f"max {lr.qp['max_ms']:.2f} ms, failures {lr.qp['failures']}")
    print(msg)
    if lr.timing is not None:
        print(f"asynchronous: {lr.timing.describe()}")
    print(f"wrote {out}/curve.csv, policy.npz, run.json", file=sys.stderr)
    return 0
