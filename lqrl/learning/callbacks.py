"""Composable run callbacks: what a learning run reports while it goes on, and how it
is stopped early.

A callback is a :class:`BaseCallback`: one method per event of a run, each
doing nothing unless overridden (the convention of stable-baselines3's
callbacks). Every learner's ``learn(callback=...)`` and every executor
(:mod:`lqrl.learning.executors`) reports the same events, in this order:

1. :meth:`BaseCallback.on_training_start` with the run's :class:`RunInfo`;
2. :meth:`BaseCallback.on_snapshot` at every policy snapshot of the result,
   the initial one (step 0) and a final partial one included; returning
   ``False`` stops the run cleanly there: its result ends at that snapshot;
3. :meth:`BaseCallback.on_improvement` after each policy improvement (its QP
   time), in an asynchronous run at the next snapshot after it;
4. :meth:`BaseCallback.on_checkpoint_possible` at each trial start of a
   reproducible (synchronous) run, with a function that captures the run's
   :class:`~lqrl.io.checkpoint.LearnerState`;
5. :meth:`BaseCallback.on_training_end` with the result (``None`` if the run
   failed; the error then propagates).

Steps count the learner's transitions: the snapshot after ``k`` of them is at
simulated time ``k · run.dt``.

The callbacks here need nothing above the learners: :class:`CallbackList`
(several, in order), :class:`FunctionCallback` (a plain
``callback(steps_done, n_steps)``), :class:`CheckpointCallback`,
:class:`ProgressBarCallback`, and the stop conditions of
:class:`lqrl.watch.callbacks.EvalCallback` (:class:`StopTrainingOnRewardThreshold`,
:class:`StopTrainingOnNoModelImprovement`). The periodic evaluation on the
model or on a plant and the watchers' adapter are in
:mod:`lqrl.watch.callbacks`.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lqrl._validation import check_int, check_positive, fail

if TYPE_CHECKING:  # pragma: no cover
    from lqrl.io.checkpoint import LearnerState
    from lqrl.learning.results import LearningResult
    from lqrl.policies.base import Policy
    from lqrl.problems.problem import Problem

__all__ = ["BaseCallback", "CallbackList", "CheckpointCallback", "FunctionCallback",
           "ImprovementInfo", "ProgressBarCallback", "RunInfo", "StopCondition",
           "StopTrainingOnNoModelImprovement", "StopTrainingOnRewardThreshold", "as_callback",
           "run_callbacks"]


@dataclass(frozen=True)
class RunInfo:
    """What a callback is told of a run when it starts.

    Attributes
    ----------
    learner : object
        The learner running (an :class:`~lqrl.learning.loop.OnlineLearner`, an
        :class:`~lqrl.redesign.LQRRedesign`, ...).
    problem : Problem
        The problem the run's policies are scored on (the one the learner was
        given).
    config : LSPIConfig
        The learner's settings (exploration schedule, snapshot interval, ...).
    dt : float
        Simulated seconds per step of the learner (``problem.dt``, times
        ``config.hold`` for a learner that holds each action).
    n_steps : int
        Steps of the whole run.
    snapshot_every, trial : int
        Steps between two snapshots, and of a trial.
    first_step : int
        0, or the step a resumed run continues from.
    reproducible : bool
        Whether the executor is reproducible (synchronous): only then are
        checkpoints offered.
    """

    learner: Any
    problem: Problem
    config: Any
    dt: float
    n_steps: int
    snapshot_every: int
    trial: int
    first_step: int = 0
    reproducible: bool = True


@dataclass(frozen=True)
class ImprovementInfo:
    """One policy improvement.

    Attributes
    ----------
    qp_ms : float or None
        The solve time (ms) of its QP (monotone learners; None when no QP was
        timed, e.g. for Algorithm 1).
    """

    qp_ms: float | None = None


class BaseCallback:
    """The events of a learning run, one method each; all do nothing here.

    Subclass and override what you need. :meth:`init_callback` (called by the
    run before :meth:`on_training_start`) stores the :class:`RunInfo` as
    :attr:`run` and the learner as :attr:`learner`.

    Attributes
    ----------
    run : RunInfo or None
        The run being reported (None before it starts).
    learner : object or None
        ``run.learner``.
    """

    #: Whether the callback needs a reproducible run (checkpoints): an
    #: asynchronous run refuses it by name.
    needs_reproducible: bool = False

    def __init__(self) -> None:
        self.run: RunInfo | None = None
        self.learner: Any = None

    def init_callback(self, run: RunInfo) -> None:
        """Take the run's :class:`RunInfo` (as :attr:`run`) before it starts.

        Parameters
        ----------
        run : RunInfo
        """
        self.run = run
        self.learner = run.learner

    def on_training_start(self, run: RunInfo) -> None:
        """The run starts (after its arguments were checked).

        Parameters
        ----------
        run : RunInfo
            The run's learner, problem, step counts and sampling period.
        """

    def on_snapshot(self, step: int, policy: Policy) -> bool | None:
        """The policy snapshot after ``step`` transitions; return ``False`` to stop.

        Parameters
        ----------
        step : int
            Transitions made so far.
        policy : Policy
            The snapshot's policy (immutable; keep it if you need it later).

        Returns
        -------
        bool or None
            ``False`` stops the run after this snapshot; anything else continues.
        """
        return None

    def on_improvement(self, step: int, info: ImprovementInfo) -> None:
        """A policy improvement.

        Parameters
        ----------
        step : int
            The transition after which the policy was improved.
        info : ImprovementInfo
            Its QP time (``info.qp_ms``).
        """

    def on_checkpoint_possible(self, step: int, capture: Callable[[], LearnerState]) -> None:
        """A trial of a reproducible run starts.

        Parameters
        ----------
        step : int
            The trial's first step.
        capture : callable
            ``capture()`` returns the run's full
            :class:`~lqrl.io.checkpoint.LearnerState` there (computed on the
            first call only).
        """

    def on_training_end(self, result: LearningResult | None) -> None:
        """The run has ended; release what you hold.

        Parameters
        ----------
        result : LearningResult or None
            What the run returns (None: it failed, and its error propagates).
        """


class CallbackList(BaseCallback):
    """Several callbacks, each told of every event in the order given.

    A snapshot stops the run if any of them returns ``False`` (all are told of
    it first).

    Parameters
    ----------
    callbacks : iterable
        Callbacks, or anything :func:`as_callback` accepts (plain callables).
    """

    def __init__(self, callbacks: Iterable[Any]) -> None:
        super().__init__()
        if isinstance(callbacks, (str, bytes)) or not isinstance(callbacks, Iterable):
            raise fail("callbacks", "an iterable of callbacks", callbacks)
        self.callbacks: list[BaseCallback] = [as_callback(c, "callbacks") for c in callbacks]

    @property
    def needs_reproducible(self) -> bool:  # type: ignore[override]
        """True if any of the callbacks needs a reproducible run."""
        return any(c.needs_reproducible for c in self.callbacks)

    def init_callback(self, run: RunInfo) -> None:
        super().init_callback(run)
        for c in self.callbacks:
            c.init_callback(run)

    def on_training_start(self, run: RunInfo) -> None:
        for c in self.callbacks:
            c.on_training_start(run)

    def on_snapshot(self, step: int, policy: Policy) -> bool:
        go = True
        for c in self.callbacks:
            go = c.on_snapshot(step, policy) is not False and go
        return go

    def on_improvement(self, step: int, info: ImprovementInfo) -> None:
        for c in self.callbacks:
            c.on_improvement(step, info)

    def on_checkpoint_possible(self, step: int, capture: Callable[[], LearnerState]) -> None:
        for c in self.callbacks:
            c.on_checkpoint_possible(step, capture)

    def on_training_end(self, result: LearningResult | None) -> None:
        # every callback is told, even if one of them raises (the first error is raised)
        error: BaseException | None = None
        for c in self.callbacks:
            try:
                c.on_training_end(result)
            except BaseException as exc:   # the others still release what they hold
                error = error or exc
        if error is not None:
            raise error


class FunctionCallback(BaseCallback):
    """A plain ``fn(steps_done, n_steps)`` as a callback: called at every snapshot
    after the first (the run's last one included); its return value is ignored.

    Parameters
    ----------
    fn : callable
        ``fn(steps_done, n_steps)``, e.g. to drive a progress bar.
    """

    def __init__(self, fn: Callable[[int, int], Any]) -> None:
        super().__init__()
        if not callable(fn):
            raise fail("callback", "a callable callback(steps_done, n_steps)", fn)
        self.fn = fn

    def on_snapshot(self, step: int, policy: Policy) -> bool:
        assert self.run is not None
        if step > 0:
            self.fn(step, self.run.n_steps)
        return True


class CheckpointCallback(BaseCallback):
    """Save the run's state at the first trial start after every ``every`` simulated
    seconds (a synchronous run; an asynchronous one refuses it by name).

    Parameters
    ----------
    path : path-like or callable
        The checkpoint file (:func:`lqrl.io.checkpoint.save_state`, written
        atomically, replaced each time), or a callable taking the
        :class:`~lqrl.io.checkpoint.LearnerState` (e.g. ``states.append``).
    every : float
        Simulated seconds between checkpoints (at least one sampling period).
    meta : dict, optional
        Stored in each checkpoint's ``meta`` (e.g. what a command line needs to
        resume).

    Attributes
    ----------
    saved : list of int
        The steps at which a checkpoint was taken, in order.
    """

    needs_reproducible = True

    def __init__(self, path: str | os.PathLike | Callable[[LearnerState], Any],
                 every: float, *, meta: dict[str, Any] | None = None) -> None:
        super().__init__()
        if path is None or not (callable(path) or isinstance(path, (str, os.PathLike))):
            raise fail("checkpoint", "a file path or a callable taking a LearnerState", path)
        if isinstance(path, (str, os.PathLike)) and not str(path):
            raise fail("checkpoint", "a file path or a callable taking a LearnerState", path)
        if every is None:
            raise fail("checkpoint_every", "simulated seconds between checkpoints", None)
        self.path = path
        self.every = check_positive("checkpoint_every", every)
        self.meta = meta
        self.saved: list[int] = []
        self._every_steps = 0

    def init_callback(self, run: RunInfo) -> None:
        super().init_callback(run)
        self._every_steps = checkpoint_steps(self.every, run.dt)

    def on_training_start(self, run: RunInfo) -> None:
        if not callable(self.path):                 # the folder of the file, made once
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)

    def on_checkpoint_possible(self, step: int, capture: Callable[[], LearnerState]) -> None:
        assert self.run is not None
        every, trial = self._every_steps, self.run.trial
        if step <= self.run.first_step or step // every <= (step - trial) // every:
            return
        state = capture()
        if self.meta is not None:
            state.meta = self.meta
        if callable(self.path):
            self.path(state)
        else:
            from lqrl.io.checkpoint import save_state

            save_state(state, Path(self.path))
        self.saved.append(step)


def checkpoint_steps(every: float, dt: float) -> int:
    """``every`` simulated seconds as steps of ``dt`` (named error below one step)."""
    steps = round(check_positive("checkpoint_every", every) / dt)
    if steps < 1:
        raise fail("checkpoint_every", f"at least one sampling period ({dt} s)", every)
    return steps


class ProgressBarCallback(BaseCallback):
    """A tqdm bar of the simulated seconds done, on a terminal only (quiet otherwise).

    Parameters
    ----------
    desc : str, optional
        The bar's label (default the learner's algorithm).
    disable : bool or None
        tqdm's ``disable``: None (default) shows the bar only on a terminal.
    """

    def __init__(self, desc: str | None = None, *, disable: bool | None = None) -> None:
        super().__init__()
        self.desc = desc
        self.disable = disable
        self.bar: Any = None

    def on_training_start(self, run: RunInfo) -> None:
        from tqdm.auto import tqdm

        label = self.desc or f"learn {getattr(run.learner, 'algorithm', '')}".strip()
        self.bar = tqdm(total=round(run.n_steps * run.dt), unit="sim-s", desc=label,
                        disable=self.disable, leave=False)
        self.bar.update(round(run.first_step * run.dt))

    def on_snapshot(self, step: int, policy: Policy) -> bool:
        if self.bar is not None and self.run is not None:
            self.bar.update(round(step * self.run.dt) - self.bar.n)
        return True

    def on_training_end(self, result: LearningResult | None) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


class StopCondition:
    """When an evaluating callback stops a run, from the scores so far (higher is better).

    :class:`lqrl.watch.callbacks.EvalCallback` asks its conditions after every
    evaluation; subclass and override :meth:`should_stop` for your own rule.
    """

    def should_stop(self, scores: Sequence[float]) -> bool:
        """Whether to stop, given every evaluation's score so far, in order.

        Parameters
        ----------
        scores : sequence of float
            The scores, the latest last.
        """
        return False


class StopTrainingOnRewardThreshold(StopCondition):
    """Stop once an evaluation scores at least ``reward_threshold``
    (stable-baselines3's name; the score is lqrl's mean discounted return).

    Parameters
    ----------
    reward_threshold : float
        The score to reach (e.g. within 1 % of the saturated LQR's).
    """

    def __init__(self, reward_threshold: float) -> None:
        if not isinstance(reward_threshold, (int, float)) or isinstance(
                reward_threshold, bool) or not math.isfinite(reward_threshold):
            raise fail("reward_threshold", "a finite score", reward_threshold)
        self.reward_threshold = float(reward_threshold)

    def should_stop(self, scores: Sequence[float]) -> bool:
        return bool(scores) and scores[-1] >= self.reward_threshold


class StopTrainingOnNoModelImprovement(StopCondition):
    """Stop when more than ``max_no_improvement_evals`` evaluations in a row have not
    beaten the best score so far (by more than ``min_delta``); stable-baselines3's
    name and rule.

    Parameters
    ----------
    max_no_improvement_evals : int
        Evaluations in a row without a new best that are tolerated (at least 0);
        one more stops the run.
    min_evals : int
        Evaluations that do not count (the rule looks at those after them).
    min_delta : float
        How much a score must exceed the best so far to count as a new best.
    """

    def __init__(self, max_no_improvement_evals: int, min_evals: int = 0,
                 min_delta: float = 0.0) -> None:
        self.max_no_improvement_evals = check_int("max_no_improvement_evals",
                                                  max_no_improvement_evals, 0)
        self.min_evals = check_int("min_evals", min_evals, 0)
        if not isinstance(min_delta, (int, float)) or isinstance(min_delta, bool) or not (
                math.isfinite(min_delta) and min_delta >= 0):
            raise fail("min_delta", "a finite score difference >= 0", min_delta)
        self.min_delta = float(min_delta)

    def should_stop(self, scores: Sequence[float]) -> bool:
        best, without = -math.inf, 0
        for i, value in enumerate(scores, 1):
            better = value > best + self.min_delta
            if better:
                best = value
            if i > self.min_evals:
                without = 0 if better else without + 1
        return without > self.max_no_improvement_evals


def as_callback(callback: Any, name: str = "callback") -> BaseCallback:
    """``callback`` as a :class:`BaseCallback`: None as an empty list, a list or
    tuple as a :class:`CallbackList`, a plain callable as a :class:`FunctionCallback`.

    Parameters
    ----------
    callback : BaseCallback, list, callable or None
    name : str
        The parameter named in the error for anything else.
    """
    if isinstance(callback, BaseCallback):
        return callback
    if callback is None:
        return CallbackList([])
    if isinstance(callback, (list, tuple)):
        return CallbackList(callback)
    if callable(callback):
        return FunctionCallback(callback)
    raise fail(name, "a BaseCallback, a list of callbacks or a callable "
               "callback(steps_done, n_steps)", callback)


def run_callbacks(callback: Any, checkpoint: Callable[[LearnerState], Any] | None = None,
                  checkpoint_every: float | None = None) -> BaseCallback:
    """The callback of a ``learn`` call: ``callback`` (:func:`as_callback`) followed by
    the :class:`CheckpointCallback` that ``checkpoint``/``checkpoint_every`` stand for.

    Parameters
    ----------
    callback : BaseCallback, list, callable or None
    checkpoint : callable, optional
        Called with each :class:`~lqrl.io.checkpoint.LearnerState`.
    checkpoint_every : float, optional
        Simulated seconds between checkpoints; needed with ``checkpoint`` and only then.
    """
    cb = as_callback(callback)
    if checkpoint is None and checkpoint_every is None:
        return cb
    if checkpoint is None:
        raise fail("checkpoint", "a callable taking a LearnerState", None)
    if not callable(checkpoint):
        raise fail("checkpoint", "a callable taking a LearnerState", checkpoint)
    return CallbackList([cb, CheckpointCallback(checkpoint, checkpoint_every)])


def capture_once(capture: Callable[[], LearnerState]) -> Callable[[], LearnerState]:
    """``capture`` computed on its first call only (every later call returns that)."""
    return functools.cache(capture)
