"""Executors of the learning loop: how the steps of a run are made.

:meth:`lqrl.learning.loop.OnlineLearner.learn` checks a run, sets up its
record and hands it to an executor:

* :class:`Synchronous` -- the paper's loop: act, accumulate, improve in turn.
  Bit-for-bit reproducible from a seed, so it can checkpoint and resume, and
  it makes the steps between two events in compiled code where the plant and
  the policy allow (:mod:`lqrl.learning.stepping`).
* :class:`Asynchronous` -- the control loop acts while a worker thread
  improves (the paper's Sec. IV-C), optionally paced at a multiple of real
  time (:mod:`lqrl.learning.asynchronous`). Results depend on thread timing,
  so checkpoints are refused by name.

Both draw their randomness with :func:`lqrl.learning.trials.trial_draws`,
record snapshots and improvements in the same
:class:`~lqrl.learning.results.RunRecord`, report the same events to the run's
callback (:mod:`lqrl.learning.callbacks`: every snapshot, every improvement,
and, in the synchronous loop, every trial start where a checkpoint can be
taken), stop cleanly after a snapshot the callback answers with ``False``,
and stop on a plant error with the record kept for the error's
``partial_result``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, NamedTuple

import numpy as np

from lqrl._validation import check_positive, fail
from lqrl.errors import PlantError
from lqrl.learning.callbacks import BaseCallback, ImprovementInfo, capture_once
from lqrl.learning.config import exploration_schedule
from lqrl.learning.results import RunRecord, TimingReport
from lqrl.learning.stepping import Segment
from lqrl.learning.trials import check_finite_transitions, trial_draws

if TYPE_CHECKING:  # pragma: no cover
    from lqrl.io.checkpoint import LearnerState
    from lqrl.learning.trials import Learner as OnlineLearner
    from lqrl.plants.base import Plant

__all__ = ["Asynchronous", "Executor", "RunPlan", "Synchronous"]


class RunPlan(NamedTuple):
    """The step counts of a run (from :meth:`OnlineLearner.validate_run`).

    Attributes
    ----------
    n_steps, trial, snap_every : int
        Steps of the run, of a trial, between two snapshots.
    checkpoint_every : int or None
        Steps between two checkpoints (None: no checkpoints).
    """

    n_steps: int
    trial: int
    snap_every: int
    checkpoint_every: int | None = None


class Executor(ABC):
    """How the steps of a run are made."""

    #: Whether the same seed gives the same run (then checkpoints and resume work).
    reproducible: ClassVar[bool] = True

    @abstractmethod
    def run(self, learner: OnlineLearner, plant: Plant, rng: np.random.Generator,
            plan: RunPlan, record: RunRecord, callback: BaseCallback,
            resume: LearnerState | None = None) -> TimingReport | None:
        """Make the run's steps; snapshots and improvements go to ``record`` and
        are reported to ``callback``, which may stop the run at a snapshot (then
        ``record.steps_done`` is that snapshot's step)."""


def _block(segments: list[Segment], n: int) -> Segment:
    """Consecutive segments as one; features only if every segment has them."""
    if not segments:
        return Segment(np.empty((0, n)), np.empty(0, dtype=np.int64), np.empty((0, n)))
    if len(segments) == 1:
        return segments[0]
    feats = None
    if all(seg.features is not None for seg in segments):
        feats = tuple(np.concatenate([seg.features[i] for seg in segments]) for i in range(3))
    return Segment(*(np.concatenate([seg[i] for seg in segments]) for i in range(3)), feats)


class Synchronous(Executor):
    """The loop of Algorithms 1 and 2, one step after the other.

    Random draws, in this order: the learner's own (the improvement samples
    of Algorithm 2), then per trial the initial state
    (``rng.uniform(low, high)``), ``trial`` uniform numbers for the ε-tests
    and ``trial`` exploratory action indices (``rng.integers``).

    Within a block of ``K_θ`` transitions the policy does not change, so the
    ``Γ``/``z`` updates of lines 7-8 are accumulated in one batch just before
    the block's improvement; this gives the same ``Γ`` as updating after every
    transition (up to floating-point summation order), since ``Γ`` is only
    read when it is solved.
    """

    def run(self, learner: OnlineLearner, plant: Plant, rng: np.random.Generator,
            plan: RunPlan, record: RunRecord, callback: BaseCallback,
            resume: LearnerState | None = None) -> None:
        cfg, prob = learner.config, learner.problem
        dt, n = prob.dt, prob.nstates
        eps0, decay = exploration_schedule(cfg, dt)
        k_theta, trial, snap_every = cfg.k_theta, plan.trial, plan.snap_every
        n_steps = plan.n_steps
        pending: list[Segment] = []          # the transitions since the last improvement
        if resume is None:
            acc = learner.start(rng)
            steps = learner.stepper(plant)
            record.snapshot(0.0, learner.policy.parameters)
            first = 0
            if callback.on_snapshot(0, learner.policy) is False:
                return None
        else:
            acc = learner.restore(resume, rng, record)
            steps = learner.stepper(plant)
            pending = learner.restore_pending(resume, steps)
            first = resume.next_step
        for start in range(first, n_steps, trial):
            callback.on_checkpoint_possible(start, capture_once(
                lambda start=start, pending=pending: learner.capture(
                    rng, acc, _block(pending, n), start, record)))
            x, random_actions, explore = trial_draws(rng, plant, prob, start, trial, eps0,
                                                     decay)       # line 3, per trial
            end = min(start + trial, n_steps)
            k = start
            while k < end:
                # act until the next improvement (k = (l+1) K_theta, line 9) or snapshot
                improve_at = max(-(-k // k_theta), 1) * k_theta
                stop = min(end, improve_at + 1, (k // snap_every + 1) * snap_every)
                i, j = k - start, stop - start
                try:
                    x, segment = steps(learner.policy, x, explore[i:j],
                                       random_actions[i:j])          # lines 5-6
                except PlantError as exc:
                    record.steps_done = k + getattr(exc, "steps_in_segment", 0)
                    raise
                pending.append(segment)
                k = stop
                if k - 1 == improve_at:
                    record.steps_done = k - 1     # as counted if lines 7-8 find a bad state
                    policy = learner.policy
                    learner.accumulate(acc, _block(pending, n), policy, k - 1)   # lines 7-8
                    pending = []
                    learner.publish(learner.improve(acc.solve(), policy))   # lines 10-11
                    record.n_improvements += 1
                    callback.on_improvement(k - 1, ImprovementInfo(learner.improvement_qp_ms()))
                record.steps_done = k
                if k % snap_every == 0:
                    record.snapshot(k * dt, learner.policy.parameters)
                    if callback.on_snapshot(k, learner.policy) is False:
                        check_finite_transitions(_block(pending, n).x_next, k - 1)
                        return None
        check_finite_transitions(_block(pending, n).x_next,
                                 n_steps - 1)   # the tail after the last improvement
        return None


@dataclass(frozen=True)
class Asynchronous(Executor):
    """Improve on a worker thread while the control loop acts.

    Parameters
    ----------
    pace : float, optional
        Pace the loop at ``pace`` × real time (1.0: one step per sampling
        period of wall-clock time, as on a real plant); unpaced by default.
        The result's ``timing`` reports deadline misses and step latencies.
    max_lag : int, optional
        Bound the improvement's backlog: before handing over a block of
        ``K_θ`` transitions, the control loop waits while more than
        ``max_lag`` earlier blocks still await their policy, so each policy
        acts within ``max_lag + 1`` blocks of its last transition however
        slow the machine. With 0, no block is ever merged into another's
        improvement and every block gives a policy; which step a policy
        first acts at still depends on thread timing. It simulates an
        improvement that is fast enough for the plant; a controller on a
        real plant never waits (None, the default).
    """

    pace: float | None = None
    max_lag: int | None = None
    reproducible: ClassVar[bool] = False

    def __post_init__(self) -> None:
        if self.pace is not None:
            check_positive("pace", self.pace)
        if self.max_lag is not None and (
                isinstance(self.max_lag, bool) or not isinstance(self.max_lag, (int, np.integer))
                or self.max_lag < 0):
            raise fail("max_lag", "a whole number of blocks >= 0, or None", self.max_lag)

    def run(self, learner: OnlineLearner, plant: Plant, rng: np.random.Generator,
            plan: RunPlan, record: RunRecord, callback: BaseCallback,
            resume: LearnerState | None = None) -> TimingReport:
        from lqrl.learning.asynchronous import run_async

        return run_async(learner, plant, rng, plan.n_steps, plan.trial, plan.snap_every,
                         callback, self.pace, record, max_lag=self.max_lag)
