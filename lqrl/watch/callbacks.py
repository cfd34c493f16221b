"""Callbacks that score a run as it goes: periodic evaluation, and watchers told live.

:class:`EvalCallback` scores the run's policy every so many simulated seconds
(at the snapshots) on the problem's model or on a plant of its own -- built
from a plant spec or a factory when the run starts, since the run's plant is
in use -- records the scores and can stop the run early
(:class:`~lqrl.learning.callbacks.StopTrainingOnRewardThreshold`,
:class:`~lqrl.learning.callbacks.StopTrainingOnNoModelImprovement`).
:class:`WatcherCallback` tells a :class:`~lqrl.watch.RunWatcher` (the
TensorBoard writer, the Jupyter live curve) of every snapshot's scores on the
model and on such a plant, ε and every improvement's QP time while the run
goes on.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from lqrl._validation import check_positive, fail
from lqrl.learning.callbacks import (
    BaseCallback,
    CallbackList,
    ImprovementInfo,
    RunInfo,
    StopCondition,
)
from lqrl.plants.base import Plant
from lqrl.watch.base import RunWatcher, epsilon_at

if TYPE_CHECKING:  # pragma: no cover
    from lqrl.learning.results import LearningResult
    from lqrl.policies.base import Policy

__all__ = ["EvalCallback", "WatcherCallback"]

_PLANT = ("None (the problem's model), a plant spec ('problem', 'linear', 'fmu:PATH?...') "
          "or a callable returning a new Plant")


class EvalCallback(BaseCallback):
    """Score the run's policy every ``every`` simulated seconds, on the model or a plant.

    The score is :func:`lqrl.score` of the snapshot's policy (the problem's
    score states, truncated within ``tol``), computed as
    :func:`lqrl.learning_curve` scores a snapshot (in compiled code on linear
    dynamics and on FMUs whose steps compile; the other paths' scores to
    rounding); on every snapshot by default, so the recorded scores are the
    run's learning curve on that plant.

    Parameters
    ----------
    plant : None, str or callable
        Where to score: None, the problem's model; a plant spec
        (:func:`lqrl.plants.spec.make_plant`: ``"problem"``, ``"linear"``,
        ``"fmu:PATH?..."``) or a callable returning a new
        :class:`~lqrl.plants.Plant` (a factory, picklable if the run is sent to
        another process): built when the run starts, closed when it ends. A plant
        instance is refused: the run's own plant is busy learning.
    every : float, optional
        Simulated seconds between evaluations (at the first snapshot at or past
        each multiple); default every snapshot.
    tol : float
        Truncation tolerance of the score.
    x0 : array_like, optional
        Initial states of the score (default the problem's score states).
    stop : StopCondition or sequence of them, optional
        Asked after each evaluation; the run stops after the first snapshot one
        of them answers True.
    callback_on_new_best, callback_after_eval : StopCondition, optional
        stable-baselines3's names for a stop condition asked after an
        evaluation with a new best score, and after every evaluation.

    Attributes
    ----------
    steps, scores : list
        The step and score of every evaluation, in order.
    best_score, best_step : float, int or None
        The highest score so far and its step.
    best_policy : Policy or None
        The policy that scored it.
    stopped_at : int or None
        The step at which a stop condition stopped the run.
    plant : Plant or None
        The plant scored on while the run goes (None on the model).
    """

    def __init__(self, plant: str | Callable[[], Plant] | None = None, *,
                 every: float | None = None, tol: float = 0.1, x0: Any = None,
                 stop: StopCondition | Sequence[StopCondition] | None = None,
                 callback_on_new_best: StopCondition | None = None,
                 callback_after_eval: StopCondition | None = None) -> None:
        super().__init__()
        if isinstance(plant, Plant) or not (plant is None or isinstance(plant, str)
                                            or callable(plant)):
            raise fail("plant", _PLANT, plant)
        self.source = plant
        self.every = None if every is None else check_positive("every", every)
        self.tol = check_positive("tol", tol)
        self.x0 = x0
        stops = [] if stop is None else [stop] if isinstance(stop, StopCondition) else stop
        if not isinstance(stops, Sequence) or isinstance(stops, str) or not all(
                isinstance(s, StopCondition) for s in stops):
            raise fail("stop", "a StopCondition or a sequence of them", stop)
        self.stop = list(stops)
        for name, cond in (("callback_on_new_best", callback_on_new_best),
                           ("callback_after_eval", callback_after_eval)):
            if cond is not None and not isinstance(cond, StopCondition):
                raise fail(name, "a StopCondition (e.g. StopTrainingOnRewardThreshold)", cond)
        self.on_new_best = callback_on_new_best
        if callback_after_eval is not None:
            self.stop.append(callback_after_eval)
        self.plant: Plant | None = None
        self._reset()

    def _reset(self) -> None:
        self.steps: list[int] = []
        self.scores: list[float] = []
        self.best_score: float | None = None
        self.best_step: int | None = None
        self.best_policy: Policy | None = None
        self.stopped_at: int | None = None
        self._next = 0

    def on_training_start(self, run: RunInfo) -> None:
        # build the plant to score on (and forget the scores of an earlier run)
        self._reset()
        self._next = run.first_step
        if self.source is None:
            return
        if isinstance(self.source, str):
            from lqrl.plants.spec import make_plant

            plant = make_plant(self.source, run.problem)
        else:
            plant = self.source()
        if not isinstance(plant, Plant):
            raise fail("plant", "a factory returning a Plant (reset, step, close, dt, "
                       "bounds)", type(plant).__name__)
        dt = run.problem.dt
        if not math.isclose(plant.dt, dt, rel_tol=1e-12):
            plant.close()
            raise fail("plant", f"a plant with dt = {dt} (the problem's)", f"dt={plant.dt}")
        self.plant = plant

    def due(self, step: int) -> bool:
        """Whether the snapshot at ``step`` is evaluated."""
        return step >= self._next

    def on_snapshot(self, step: int, policy: Policy) -> bool:
        # score the snapshot if due; False once a stop condition says so
        from lqrl.evaluation.scoring import learning_curve

        if not self.due(step):
            return True
        assert self.run is not None
        every = None if self.every is None else max(1, round(self.every / self.run.dt))
        self._next = step + 1 if every is None else (step // every + 1) * every
        value = float(learning_curve(self.run.problem, _one_snapshot(self.run, policy, step),
                                     self.x0, self.tol, plant=self.plant)[1][0])
        self.steps.append(step)
        self.scores.append(value)
        new_best = self.best_score is None or value > self.best_score
        if new_best:
            self.best_score, self.best_step, self.best_policy = value, step, policy
        stops = [*self.stop, *([self.on_new_best] if new_best and self.on_new_best else [])]
        if any(s.should_stop(self.scores) for s in stops):
            self.stopped_at = step
            return False
        return True

    def score_at(self, step: int) -> float | None:
        """The score of the evaluation at ``step`` (None if that snapshot was not scored)."""
        return self.scores[-1] if self.steps and self.steps[-1] == step else None

    def on_training_end(self, result: LearningResult | None) -> None:
        # close the plant built at the start
        if self.plant is not None:
            plant, self.plant = self.plant, None
            plant.close()


def _one_snapshot(run: RunInfo, policy: Policy, step: int) -> LearningResult:
    """``policy`` as a run's result of one snapshot, for :func:`lqrl.learning_curve`
    (which scores in compiled code where the plant allows, as at the end of a run)."""
    from lqrl.learning.results import LearningResult

    learner, params = run.learner, np.asarray(policy.parameters)
    prob = getattr(learner, "problem", run.problem)      # the learner's actions
    return LearningResult(
        algorithm=str(getattr(learner, "algorithm", "")), times=np.array([step * run.dt]),
        params=params[None], grid=getattr(learner, "grid", None),
        actions=np.asarray(prob.actions), input_low=prob.input_low,
        input_high=prob.input_high, seed=None, wall_time_s=0.0, n_steps=step,
        n_improvements=0, config=run.config, prototype=policy)


class WatcherCallback(CallbackList):
    """Tell a :class:`~lqrl.watch.RunWatcher` of a run's events while it goes on.

    At the start the LQR reference lines; at every snapshot ε and the scores
    on the model and/or on a plant of its own (each an :class:`EvalCallback`);
    each improvement's QP time; the end.

    Parameters
    ----------
    watcher : RunWatcher
    model : bool or EvalCallback
        Score the snapshots on the problem's model: True (each snapshot), False
        (not), or the :class:`EvalCallback` that does (its scores are reported
        as ``score``).
    plant : EvalCallback, str, callable or None
        Also score the snapshots on a plant of their own: an
        :class:`EvalCallback` (its scores are reported as ``score_plant``), or
        a plant spec or factory for one scoring every snapshot; None: not on a
        plant.
    tol : float
        Truncation tolerance of the scores of the evaluations built here.
    lqr_reference : bool
        Report the saturated discounted LQR's scores (``"lqr_model"``,
        ``"lqr_plant"``) as the reference lines at the start.
    description : str
        A text describing the run (the watcher's ``on_start``).
    close : bool
        End the watcher (``on_end``) when the run ends; False leaves it to the
        caller, who may report more.

    Attributes
    ----------
    model, plant_eval : EvalCallback or None
        The evaluations on the model and on the plant.
    reported : set of int
        The snapshot steps reported.
    improvements : int
        Improvements reported.
    """

    def __init__(self, watcher: RunWatcher, *, model: bool | EvalCallback = True,
                 plant: EvalCallback | str | Callable[[], Plant] | None = None,
                 tol: float = 0.1, lqr_reference: bool = True, description: str = "",
                 close: bool = True) -> None:
        if not isinstance(watcher, RunWatcher):
            raise fail("watcher", "an lqrl.watch.RunWatcher", type(watcher).__name__)
        self.watcher = watcher
        if isinstance(model, bool):
            self.model = EvalCallback(None, tol=tol) if model else None
        elif isinstance(model, EvalCallback):
            self.model = model
        else:
            raise fail("model", "True, False or an EvalCallback", model)
        self.plant_eval = plant if isinstance(plant, EvalCallback) or plant is None else (
            EvalCallback(plant, tol=tol))
        super().__init__([c for c in (self.model, self.plant_eval) if c is not None])
        self.tol, self.lqr_reference = check_positive("tol", tol), bool(lqr_reference)
        self.description, self.close_watcher = str(description), bool(close)
        self.reported: set[int] = set()
        self.improvements = 0

    def on_training_start(self, run: RunInfo) -> None:
        # build the evaluations' plant, score the LQR references, start the watcher
        super().on_training_start(run)
        self.reported, self.improvements = set(), 0
        references = {}
        if self.lqr_reference and (self.model is not None or self.plant_eval is not None):
            from lqrl.evaluation.scoring import lqr_score

            if self.model is not None:
                references["lqr_model"] = lqr_score(run.problem, self.model.tol)
            if self.plant_eval is not None:
                references["lqr_plant"] = lqr_score(run.problem, self.plant_eval.tol,
                                                    self.plant_eval.plant)
        self.watcher.on_start(dt=run.dt, references=references, description=self.description)

    def on_snapshot(self, step: int, policy: Policy) -> bool:
        # score the snapshot (where due) and report it with ε
        go = super().on_snapshot(step, policy)
        assert self.run is not None
        model = None if self.model is None else self.model.score_at(step)
        plant = None if self.plant_eval is None else self.plant_eval.score_at(step)
        self.watcher.on_snapshot(step, epsilon=epsilon_at(self.run.config, self.run.dt, step),
                                 score=model, score_plant=plant)
        self.reported.add(step)
        return go

    def on_improvement(self, step: int, info: ImprovementInfo) -> None:
        # report the improvement's QP time (if it timed one)
        if info.qp_ms is not None:
            self.watcher.on_improvement(step, info.qp_ms)
            self.improvements += 1

    def on_training_end(self, result: LearningResult | None) -> None:
        # close the evaluations' plant; end the watcher unless ``close`` is False
        try:
            super().on_training_end(result)
        finally:
            if self.close_watcher:
                self.watcher.on_end()
