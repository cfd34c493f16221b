"""A learning run as TensorBoard scalars (tensorboardX), and a reader of them.

:class:`TensorBoardWriter` is a :class:`~lqrl.watch.RunWatcher` writing one
run into one folder (a TensorBoard "run"): ``lqrl train --tensorboard DIR``
writes ``DIR``, ``lqrl reproduce --tensorboard DIR`` one sub-folder per run
(``DIR/VARIANT/run-NNN``, :func:`run_folder`), from the worker computing the
run while it goes on, or from a finished run's record (:func:`write_record`)
where the worker's files are not the user's (a Dask cluster). Watch them with
``tensorboard --logdir DIR`` (TensorBoard itself is not needed to write them).

A run computed again into its folder (a reproduction resumed after an
interruption, or repeated into the same ``DIR``) starts with TensorBoard's
purge marker (``restart=True``): the earlier event files stay, but TensorBoard
and :func:`read_scalars` show only the scalars written since.

The scalars, each at the step of its sample index (simulated time ``step · dt``):

=========================  ================================================
tag                        value
=========================  ================================================
``score/model``            the snapshot's score on the problem's model
``score/plant``            its score on the plant learned on (an FMU, ...)
``reference/lqr_model``    the saturated LQR's score on the model (a line)
``reference/lqr_plant``    the saturated LQR's score on the plant (a line)
``exploration/epsilon``    the exploration rate ε at the snapshot
``qp/solve_ms``            each improvement's QP time (monotone learners)
=========================  ================================================

The writer needs the optional extra ``lqrl[tensorboard]`` (tensorboardX, about
5 MB with protobuf; TensorBoard's own package with its server is about 90 MB);
:func:`read_scalars` needs only its protobuf definitions.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from typing import Any

from lqrl.errors import DependencyError, ResultsError
from lqrl.watch.base import RunWatcher, learner_step

__all__ = ["TAGS", "TensorBoardWriter", "check_available", "has_record", "read_scalars",
           "run_folder", "write_record"]

#: Every scalar tag the writer may write.
TAGS: tuple[str, ...] = ("score/model", "score/plant", "reference/lqr_model",
                         "reference/lqr_plant", "exploration/epsilon", "qp/solve_ms")

_INSTALL = 'pip install "lqrl[tensorboard]"'


def check_available() -> None:
    """Raise :class:`~lqrl.errors.DependencyError` (with the install command) unless
    tensorboardX can be imported."""
    _tensorboardx()


def _tensorboardx() -> Any:
    try:
        import tensorboardX
    except ImportError as exc:
        raise DependencyError(f"the TensorBoard writer needs tensorboardX ({exc}); install "
                              f"it with {_INSTALL}") from exc
    return tensorboardX


class TensorBoardWriter(RunWatcher):
    """Write the events of one learning run as TensorBoard scalars into ``logdir``.

    Parameters
    ----------
    logdir : path-like
        The run's folder (created). Event files of an earlier run there are
        kept: TensorBoard shows them as one run, so give each run its own folder.
    flush_secs : float
        At most this many seconds between a scalar and its appearance on disk.
    restart : bool
        Start with TensorBoard's purge marker at step 0: what earlier event files
        in ``logdir`` hold is hidden (kept on disk), so a run computed again
        replaces its earlier, perhaps partial, curve.

    Examples
    --------
    >>> writer = TensorBoardWriter("tb/monotone")                 # doctest: +SKIP
    >>> run_experiment(TrainConfig(duration=60), watcher=writer)  # doctest: +SKIP
    """

    def __init__(self, logdir: str | os.PathLike, *, flush_secs: float = 5.0,
                 restart: bool = False) -> None:
        self.logdir = Path(logdir)
        self._writer = _tensorboardx().SummaryWriter(logdir=str(self.logdir),
                                                     flush_secs=flush_secs,
                                                     purge_step=0 if restart else None)
        self._references: dict[str, float] = {}

    def on_start(self, *, dt: float, references: dict[str, float] | None = None,
                 description: str = "") -> None:
        """Record the references (drawn at every snapshot) and the run's description."""
        self._references.update(references or {})
        if description:
            self._writer.add_text("run", description, 0)

    def on_reference(self, name: str, value: float) -> None:
        """A reference known later; drawn at every snapshot reported from now on."""
        self._references[name] = float(value)

    def on_snapshot(self, step: int, *, epsilon: float | None = None,
                    score: float | None = None, score_plant: float | None = None) -> None:
        """``score/model``, ``score/plant``, ``exploration/epsilon`` and the reference
        lines at ``step`` (what is None is not written)."""
        w = self._writer
        if score is not None:
            w.add_scalar("score/model", float(score), step)
            if "lqr_model" in self._references:
                w.add_scalar("reference/lqr_model", self._references["lqr_model"], step)
        if score_plant is not None:
            w.add_scalar("score/plant", float(score_plant), step)
            if "lqr_plant" in self._references:
                w.add_scalar("reference/lqr_plant", self._references["lqr_plant"], step)
        if epsilon is not None:
            w.add_scalar("exploration/epsilon", float(epsilon), step)

    def on_improvement(self, step: int, qp_ms: float) -> None:
        """``qp/solve_ms`` at ``step``."""
        self._writer.add_scalar("qp/solve_ms", float(qp_ms), step)

    def on_end(self) -> None:
        """Flush and close the event file."""
        self._writer.close()


def run_folder(logdir: str | os.PathLike, variant: str, run: int) -> Path:
    """The folder of one run of ``lqrl reproduce --tensorboard logdir``:
    ``logdir/VARIANT/run-NNN``."""
    return Path(logdir) / str(variant) / f"run-{int(run):03d}"


def write_record(record: dict[str, Any], logdir: str | os.PathLike, *, dt: float,
                 config: Any, references: dict[str, float] | None = None,
                 description: str = "") -> Path:
    """Write a finished run's record (:func:`lqrl.reproduction.runner.run_one`) as one
    TensorBoard run into ``logdir/VARIANT/run-NNN`` (:func:`run_folder`, replacing
    what an earlier computation of the run wrote there); returns that folder.

    What is written is what a :class:`TensorBoardWriter` watching the run is
    told (:func:`lqrl.watch.base.replay`), at the same steps; the improvements'
    steps are taken as every ``k_theta`` learner steps, since the record keeps
    their times only.

    Parameters
    ----------
    record : dict
        The run record (``algorithm``, ``run``, ``times``, ``scores``, optionally
        ``scores_plant``, ``qp_solve_ms``, ``n_improvements``).
    logdir : path-like
    dt : float
        The problem's sampling period (s); a learner step is ``dt · config.hold``.
    config : LSPIConfig
        The run's learner settings (for ε and the improvement steps).
    references : dict, optional
        The reference lines (``"lqr_model"``, ``"lqr_plant"``).
    description : str
        The run's text (its configuration, as the live writer has it).
    """
    from lqrl.watch.base import replay

    folder = run_folder(logdir, record["algorithm"], record["run"])
    writer = TensorBoardWriter(folder, restart=True)
    try:
        writer.on_start(dt=dt, references=references, description=description)
        qp_ms = record.get("qp_solve_ms", [])
        replay(writer, dt=learner_step(dt, config), config=config,
               times=record["times"], scores=record.get("scores"),
               scores_plant=record.get("scores_plant"), qp_ms=qp_ms,
               n_improvements=record.get("n_improvements"))
    finally:
        writer.on_end()
    return folder


def has_record(record: dict[str, Any], logdir: str | os.PathLike, *, dt: float,
               config: Any) -> bool:
    """Whether the run folder of ``record`` under ``logdir`` already shows every one of
    its snapshots (ε at each of their steps: a run written whole, live or from
    its record), so that it need not be written again."""
    folder = run_folder(logdir, record["algorithm"], record["run"])
    if not any(folder.glob("events.out.tfevents.*")):
        return False
    step_dt = learner_step(dt, config)
    logged = {s for s, _ in read_scalars(folder).get("exploration/epsilon", [])}
    return all(round(t / step_dt) in logged for t in record["times"])


def _records(path: Path) -> list[bytes]:
    """The payloads of a TFRecord file (length, CRC, data, CRC per record; the CRCs
    are not checked, a truncated last record is dropped: it was being written)."""
    data, out, i = path.read_bytes(), [], 0
    while i + 12 <= len(data):
        (length,) = struct.unpack_from("<Q", data, i)
        end = i + 12 + length + 4
        if end > len(data):
            break
        out.append(data[i + 12:i + 12 + length])
        i = end
    return out


def read_scalars(logdir: str | os.PathLike) -> dict[str, list[tuple[int, float]]]:
    """Every scalar in the event files of ``logdir`` (not its sub-folders):
    ``{tag: [(step, value), ...]}`` in the order written, as TensorBoard shows them
    (a purge marker, :class:`TensorBoardWriter`'s ``restart``, hides the scalars
    written before it at or after its step).

    Raises
    ------
    ResultsError
        ``logdir`` holds no event file.
    DependencyError
        tensorboardX is not installed.
    """
    _tensorboardx()
    from tensorboardX.proto.event_pb2 import Event

    files = list(Path(logdir).glob("events.out.tfevents.*"))
    if not files:
        raise ResultsError(f"tensorboard: expected event files in {str(logdir)!r}, got none")
    events = [[Event.FromString(payload) for payload in _records(path)] for path in files]
    # in the order written (a file's first event is stamped when it was opened)
    order = sorted(range(len(files)), key=lambda k: (
        events[k][0].wall_time if events[k] else float("inf"), files[k].name))
    scalars: dict[str, list[tuple[int, float]]] = {}
    for k in order:
        for event in events[k]:
            if event.HasField("session_log") and event.session_log.status == \
                    event.session_log.START:
                # TensorBoard's purge: a restarted run hides what came at or after it
                scalars = {tag: kept for tag, pairs in scalars.items()
                           if (kept := [p for p in pairs if p[0] < event.step])}
            for value in event.summary.value:
                if value.HasField("simple_value"):
                    scalars.setdefault(value.tag, []).append((int(event.step),
                                                              float(value.simple_value)))
    return scalars
