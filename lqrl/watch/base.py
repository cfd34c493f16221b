"""The events of a learning run as a watcher receives them, and the callback that
reports them while it runs."""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence
from typing import Any

from lqrl._validation import fail
from lqrl.learning.config import LSPIConfig, exploration_schedule

__all__ = ["RunWatcher", "epsilon_at", "learner_step", "replay", "snapshot_callback"]


class RunWatcher:
    """What a watched learning run reports, one method per event (all do nothing here).

    Steps are sample indices: the snapshot after ``k`` transitions has step
    ``k`` and simulated time ``k · dt``. A run reports :meth:`on_start` first,
    :meth:`on_end` last. Through a :class:`~lqrl.watch.callbacks.WatcherCallback`
    the snapshots' scores on the model and on a plant of the callback's own,
    and the improvements' QP times, come while the run goes on;
    :func:`lqrl.training.run_experiment` reports what could not be scored live
    (the scores on the run's own plant when no second instance of it can be
    built) when the run ends.
    """

    def on_start(self, *, dt: float, references: dict[str, float] | None = None,
                 description: str = "") -> None:
        """The run starts: its sampling period, reference scores (``"lqr_model"``,
        ``"lqr_plant"``, drawn as lines) and a text describing it."""

    def on_reference(self, name: str, value: float) -> None:
        """A reference score known only later (e.g. the LQR's score on the plant)."""

    def on_snapshot(self, step: int, *, epsilon: float | None = None,
                    score: float | None = None, score_plant: float | None = None) -> None:
        """The policy snapshot after ``step`` transitions: its score on the model
        and/or on the plant, and the exploration rate ε at that step."""

    def on_improvement(self, step: int, qp_ms: float) -> None:
        """A policy improvement after ``step`` transitions whose QP took ``qp_ms``."""

    def on_end(self) -> None:
        """The run has ended: flush and release what the watcher holds."""


def epsilon_at(config: LSPIConfig, dt: float, step: int) -> float:
    """The exploration rate ε of ``config`` at sample ``step`` (``ε_0 ρ^k``,
    :func:`lqrl.learning.config.exploration_schedule`)."""
    eps0, decay = exploration_schedule(config, dt)
    return float(eps0 * decay ** step) if decay else (float(eps0) if step == 0 else 0.0)


def learner_step(dt: float, config: Any) -> float:
    """Simulated seconds per step of the learner: the sampling period ``dt`` times the
    samples it holds each action for (``config.hold``, 1 without)."""
    return dt * getattr(config, "hold", 1)


def replay(watcher: RunWatcher, *, dt: float, config: LSPIConfig, times: Sequence[float],
           scores: Sequence[float] | None = None,
           scores_plant: Sequence[float] | None = None,
           qp_ms: Sequence[float] = (), n_improvements: int | None = None,
           reported: Collection[int] = (), model_reported: Collection[int] = (),
           plant_reported: Collection[int] = (), improvements_reported: int = 0) -> None:
    """Tell ``watcher`` of a finished run's snapshots and improvements, except what it
    was told while the run went on.

    The one definition of what a run's curve reports after the fact: each
    snapshot at ``times[i]`` becomes the step ``round(times[i] / dt)`` with ε
    there (unless the step is in ``reported``), ``scores[i]`` (unless in
    ``model_reported``) and ``scores_plant[i]`` (unless in ``plant_reported``).
    The QP times are the improvements' in order, each ``k_theta`` learner steps
    after the last, preceded by those of fits made before the first transition
    (step 0: the fit of an LQR seed), as many as there are times beyond
    ``n_improvements`` (with fewer times than improvements, the steps are
    unknown and numbered ``1, 2, ...``); all but the last
    ``improvements_reported`` are reported. Neither ``on_start`` nor ``on_end``
    is called.

    Parameters
    ----------
    watcher : RunWatcher
    dt : float
        Simulated seconds per step of the learner (the problem's ``dt`` times
        ``config.hold``).
    config : LSPIConfig
        The run's learner settings (the exploration schedule, ``k_theta``).
    times : sequence of float
        Simulated times of the snapshots (s).
    scores, scores_plant : sequence of float, optional
        Their scores on the model and on the plant (None: not scored there).
    qp_ms : sequence of float
        Every improvement's QP time (ms), in order.
    n_improvements : int, optional
        Improvements made (default ``len(qp_ms)``).
    reported, model_reported, plant_reported : collection of int
        Steps whose ε, model score and plant score the watcher already has.
    improvements_reported : int
        Improvements the watcher already has (the last ones of ``qp_ms``).
    """
    for i, t in enumerate(times):
        step = round(t / dt)
        epsilon = None if step in reported else epsilon_at(config, dt, step)
        model = None if scores is None or step in model_reported else float(scores[i])
        plant = None if scores_plant is None or step in plant_reported else float(
            scores_plant[i])
        if epsilon is not None or model is not None or plant is not None:
            watcher.on_snapshot(step, epsilon=epsilon, score=model, score_plant=plant)
    times_ms = [float(ms) for ms in qp_ms]
    made = len(times_ms) if n_improvements is None else int(n_improvements)
    before = len(times_ms) - made           # fits before the first transition (a seed)
    steps = ([0] * before + [(i + 1) * config.k_theta for i in range(made)] if before >= 0
             else list(range(1, len(times_ms) + 1)))
    for step, ms in list(zip(steps, times_ms))[:max(len(times_ms) - improvements_reported, 0)]:
        watcher.on_improvement(step, ms)


def snapshot_callback(learner: Any, watcher: RunWatcher, *, tol: float = 0.1,
                      score_model: bool = True,
                      then: Callable[[int, int], None] | None = None) -> Any:
    """The callback for ``learner.learn`` that reports each snapshot to ``watcher``:
    its step, ε and (with ``score_model``) the score of the snapshot's policy on
    the problem's model; the watcher is started (``on_start``) but not ended.

    A :class:`~lqrl.watch.callbacks.WatcherCallback` (without LQR reference
    lines and without ``on_end``), followed by ``then``.

    Parameters
    ----------
    learner : OnlineLearner
        The learner whose ``learn`` gets the callback.
    watcher : RunWatcher
    tol : float
        Truncation tolerance of the score (:func:`lqrl.score`).
    score_model : bool
        Score each snapshot on the model (False: report ε only).
    then : callable, optional
        Another ``callback(steps_done, n_steps)`` called afterwards (a progress bar).

    Returns
    -------
    lqrl.learning.callbacks.BaseCallback
    """
    from lqrl.learning.callbacks import CallbackList
    from lqrl.watch.callbacks import WatcherCallback

    if not isinstance(watcher, RunWatcher):
        raise fail("watcher", "an lqrl.watch.RunWatcher", type(watcher).__name__)
    live = WatcherCallback(watcher, model=score_model, tol=tol, lqr_reference=False,
                           close=False)
    return live if then is None else CallbackList([live, then])
