"""The events of a learning run as a watcher receives them, and the callback that
reports them while it runs."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from lqrl._validation import fail
from lqrl.learning.config import LSPIConfig, exploration_schedule

__all__ = ["RunWatcher", "epsilon_at", "snapshot_callback"]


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
