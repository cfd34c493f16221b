"""Asynchronous policy improvement and paced real-time runs (the paper's Sec. IV-C).

The paper notes that a constrained improvement takes far longer than a
sampling period and proposes to improve the policy "asynchronously, on a
different thread than the one responsible with controlling the system". Here the
control loop only acts with the last published policy, applies the action and
records the transition; every ``K_θ`` transitions it hands the block to an
:class:`ImprovementWorker` thread, which accumulates ``Γ``/``z`` (lines 7-8,
with the policy each transition was made under), solves for ``θ`` and runs the
improvement, then publishes the new policy. The control loop never waits for
it: blocks that arrive while the worker is busy are merged into its next
improvement.

Results of an asynchronous run depend on thread timing and are not bit-for-bit
reproducible; a synchronous run is. ``pace=1.0`` paces the loop at one step per
sampling period of wall-clock time, like a controller on a real plant; ``pace=10``
runs ten times faster than real time with the same deadline logic.
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lqrl.errors import LqrlError
from lqrl.learning.callbacks import BaseCallback, ImprovementInfo
from lqrl.learning.config import exploration_schedule
from lqrl.learning.lstdq import LSTDQ
from lqrl.learning.results import TimingReport
from lqrl.learning.stepping import Segment
from lqrl.learning.trials import check_finite_transitions, trial_draws

if TYPE_CHECKING:  # pragma: no cover
    from lqrl.learning.results import RunRecord
    from lqrl.learning.trials import Learner as OnlineLearner
    from lqrl.plants.base import Plant
    from lqrl.policies.base import Policy

__all__ = ["ImprovementWorker", "TimingReport", "run_async"]


@dataclass(frozen=True)
class _Block:
    xs: list[np.ndarray]
    aa: list[int]
    xn: list[np.ndarray]
    policy: Policy           # the policy the transitions were made under (line 7)
    last_step: int
    improve: bool            # a full K_theta block: improve after accumulating it


class ImprovementWorker:
    """A thread that owns ``Γ``/``z`` and turns blocks of transitions into policies.

    Parameters
    ----------
    learner : OnlineLearner
        Supplies ``accumulate``, ``improve`` and ``publish``.
    acc : LSTDQ
        The accumulator, used only by this thread once started.
    """

    def __init__(self, learner: OnlineLearner, acc: LSTDQ) -> None:
        self._learner = learner
        self._acc = acc
        self._queue: queue.SimpleQueue[_Block | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._loop, name="lqrl-improvement", daemon=True)
        self.error: BaseException | None = None
        #: ``last_step`` of every policy published, in order.
        self.published: list[int] = []
        #: ``(last_step, ImprovementInfo)`` of every policy published, in order.
        self.improvements: list[tuple[int, ImprovementInfo]] = []
        self.merged_blocks = 0
        self._submitted = 0              # full blocks handed over ...
        self._improved = 0               # ... and full blocks turned into a policy
        self._done = threading.Condition()
        self._thread.start()

    def submit(self, block: _Block) -> None:
        """Queue a block; never blocks. Re-raises a failure of the worker.

        A non-finite plant state in the block stops the run here, in the control
        loop, at the block that holds it (as in a synchronous run), not later
        when the worker gets to it.
        """
        self.check()
        check_finite_transitions(block.xn, block.last_step)
        if block.improve:
            self._submitted += 1
        self._queue.put(block)

    def wait_for_backlog(self, most: int) -> None:
        """Block until at most ``most`` full blocks handed over await their policy.

        Returns at once if the worker fails or stops (its error is raised by the
        next :meth:`submit` or :meth:`close`).
        """
        with self._done:
            while (self._submitted - self._improved > most and self.error is None
                   and self._thread.is_alive()):
                self._done.wait(0.1)

    def check(self) -> None:
        """Raise the worker's error, if it failed."""
        if isinstance(self.error, LqrlError):
            raise self.error
        if self.error is not None:
            raise LqrlError(f"asynchronous improvement failed: {self.error!r}") from self.error

    def _loop(self) -> None:
        learner, acc = self._learner, self._acc
        try:
            while True:
                item = self._queue.get()
                if item is None:
                    return
                items, stop = [item], False
                while True:                      # merge whatever else is waiting
                    try:
                        nxt = self._queue.get_nowait()
                    except queue.Empty:
                        break
                    if nxt is None:
                        stop = True
                        break
                    items.append(nxt)
                n = learner.problem.nstates
                for b in items:
                    block = Segment(np.asarray(b.xs, dtype=float).reshape(-1, n),
                                    np.asarray(b.aa, dtype=np.int64),
                                    np.asarray(b.xn, dtype=float).reshape(-1, n))
                    learner.accumulate(acc, block, b.policy, b.last_step)
                if any(b.improve for b in items):
                    self.merged_blocks += sum(b.improve for b in items) - 1
                    new = learner.improve(acc.solve(), learner.policy)
                    info = ImprovementInfo(learner.improvement_qp_ms())
                    learner.publish(new, items[-1].last_step)
                    self.improvements.append((items[-1].last_step, info))
                    self.published.append(items[-1].last_step)
                with self._done:
                    self._improved += sum(b.improve for b in items)
                    self._done.notify_all()
                if stop:
                    return
        except BaseException as exc:  # reported to the control loop, never lost
            self.error = exc

    def close(self, timeout: float = 30.0) -> None:
        """Stop the thread after the queued work; raise if it failed or hangs."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join(timeout)
            if self._thread.is_alive():
                raise LqrlError(f"asynchronous improvement did not stop within {timeout} s")
        self.check()


def run_async(learner: OnlineLearner, plant: Plant, rng: np.random.Generator, n_steps: int,
              trial: int, snap_every: int, callback: BaseCallback,
              pace: float | None, record: RunRecord,
              max_lag: int | None = None) -> TimingReport:
    """The control loop of an asynchronous run, paced at ``pace`` × real time if given.

    With ``max_lag``, the loop waits before handing over a full block while more
    than ``max_lag`` earlier full blocks still await their policy
    (:class:`lqrl.learning.executors.Asynchronous`).

    Draws its randomness exactly like the synchronous loop
    (:class:`lqrl.learning.executors.Synchronous`, via
    :func:`lqrl.learning.trials.trial_draws`). ``callback`` is told of every
    snapshot in the control loop, and there, at each snapshot, of the
    improvements the worker published since the last one (so a callback never
    runs on the worker thread); a snapshot it answers with ``False`` ends the
    run there. A slow callback delays the control loop: in a paced run its time
    counts against the step deadlines.
    """
    cfg, prob = learner.config, learner.problem
    dt = prob.dt
    acc = learner.start(rng)
    eps0, decay = exploration_schedule(cfg, dt)
    actions, k_theta = prob.actions, cfg.k_theta
    record.snapshot(0.0, learner.policy.parameters)
    lags: list[int] = []
    latencies: list[float] = []
    misses = 0
    xs: list[np.ndarray] = []
    xn: list[np.ndarray] = []
    aa: list[int] = []
    current = learner.current
    act = current.policy.act
    realtime = pace is not None
    period = dt / pace if pace is not None else 0.0
    old_switch = sys.getswitchinterval()
    if realtime:
        sys.setswitchinterval(min(old_switch, 2e-4))   # let the control thread in quickly
    worker = ImprovementWorker(learner, acc)
    snapped = current
    told = 0                    # improvements reported to the callback

    def tell_improvements() -> int:
        done = worker.improvements[told:]      # appended by the worker: read a copy
        for step, info in done:
            callback.on_improvement(step, info)
        return told + len(done)

    go = callback.on_snapshot(0, current.policy) is not False
    t_start = time.perf_counter()
    try:
        for start in range(0, n_steps if go else 0, trial):
            x, draws, coins = trial_draws(rng, plant, prob, start, trial, eps0, decay)
            random_actions, explore = draws.tolist(), coins.tolist()
            for i in range(min(trial, n_steps - start)):
                k = start + i
                if realtime:
                    instant = t_start + k * period
                    delay = instant - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                if learner.current is not current:           # a new policy arrived
                    if xs:                                   # close the old policy's segment
                        worker.submit(_Block(xs, aa, xn, current.policy, k - 1, False))
                        xs, xn, aa = [], [], []
                    current = learner.current
                    act = current.policy.act
                    lags += [k - s for s in worker.published[len(lags):]]   # incl. skipped
                a = random_actions[i] if explore[i] else act(x)
                x_next = plant.step(actions[a])
                xs.append(x)
                xn.append(x_next)
                aa.append(a)
                x = x_next
                if k and k % k_theta == 0:
                    if max_lag is not None:
                        worker.wait_for_backlog(max_lag)
                    worker.submit(_Block(xs, aa, xn, current.policy, k, True))
                    xs, xn, aa = [], [], []
                record.steps_done = k + 1
                if realtime:
                    done = time.perf_counter()
                    latencies.append(done - instant)
                    if done > instant + period:
                        misses += 1
                if (k + 1) % snap_every == 0:
                    snapped = learner.current
                    record.snapshot((k + 1) * dt, snapped.policy.parameters)
                    told = tell_improvements()
                    if k + 1 < n_steps and callback.on_snapshot(k + 1, snapped.policy) is False:
                        go = False             # (the last snapshot is told once it is final)
                        break
            if not go:
                break
        check_finite_transitions(xn, record.steps_done - 1)
    except BaseException as exc:
        # the loop's own error (a PlantError carrying how far the run got) is the one to
        # report: a worker that fails to stop too is noted on it, never put in its place
        sys.setswitchinterval(old_switch)
        try:
            worker.close()
        except BaseException as close_error:   # any: exc must not be replaced
            exc.add_note(f"the asynchronous improvement also failed: {close_error!r}")
        raise
    sys.setswitchinterval(old_switch)
    worker.close()
    tell_improvements()
    # policies published after the last step: in effect from the run's end on, and (in a
    # run not stopped early) the last of them is the run's final policy
    end = record.steps_done
    lags += [end - s for s in worker.published[len(lags):]]
    if go and n_steps % snap_every == 0:     # the last snapshot: the run's final policy
        final = learner.policy
        record.snaps[-1] = final.parameters.copy()
        callback.on_snapshot(n_steps, final)
    lat = np.asarray(latencies) * 1e3
    report = TimingReport(
        improvement_lag_steps=np.asarray(lags, dtype=int), deadline_misses=misses,
        worst_step_latency_ms=float(lat.max()) if lat.size else float("nan"),
        p99_step_latency_ms=float(np.percentile(lat, 99)) if lat.size else float("nan"),
        merged_blocks=worker.merged_blocks, paced=realtime,
    )
    record.n_improvements = len(worker.published)
    return report
