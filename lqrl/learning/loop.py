"""The interaction loop of online LSPI, shared by Algorithms 1 and 2.

:class:`OnlineLearner` runs ε-greedy exploration with an exponential schedule,
trials of fixed length from uniformly random initial states, LSTD-Q
accumulation of every transition, and a policy improvement every ``K_θ``
transitions; the two algorithms (:mod:`lqrl.learning.algorithms`) differ only in the
policy: greedy in ``Q̂`` (Algorithm 1, line 11) or a monotone RBF policy fitted
by a QP (Algorithm 2, line 11).

Within a block of ``K_θ`` transitions the policy does not change, so the
``Γ``/``z`` updates of line 7-8 of the block are accumulated in one batch just
before the block's improvement; this gives the same ``Γ`` as updating after
every transition (up to floating-point summation order), since ``Γ`` is only
read when it is solved.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from lqrl._validation import check_positive, check_seed, fail
from lqrl.control.lqr import LQRDesign, discounted_lqr
from lqrl.control.seeding import lqr_q_parameters
from lqrl.errors import PlantError
from lqrl.io.checkpoint import LearnerState
from lqrl.learning.asynchronous import run_async
from lqrl.learning.basis import RBFGrid, StateActionBasis
from lqrl.learning.config import LSPIConfig, exploration_schedule
from lqrl.learning.lstdq import LSTDQ
from lqrl.learning.results import LearningResult, RunRecord
from lqrl.learning.run_size import RunSize, check_fits, estimate_run_size
from lqrl.learning.stepping import CompiledSteps, PythonSteps, Segment, make_stepper
from lqrl.learning.trials import Published, check_finite_transitions, trial_draws
from lqrl.plants.base import Plant
from lqrl.policies.base import Policy
from lqrl.problems.problem import Problem

__all__ = ["LSPIConfig", "LearningResult", "OnlineLearner", "Published", "RunRecord",
           "check_finite_transitions", "exploration_schedule", "trial_draws"]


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


class OnlineLearner:
    """The interaction loop shared by Algorithms 1 and 2 (subclassed by each)."""

    algorithm = ""

    def __init__(self, problem: Problem, config: LSPIConfig | None = None,
                 plant: Plant | None = None) -> None:
        if not isinstance(problem, Problem):
            raise fail("problem", "an lqrl.Problem", type(problem).__name__)
        self.problem = problem
        self.config = config or LSPIConfig()
        if len(self.config.sizes) != problem.nstates:
            raise fail("config.sizes", f"{problem.nstates} grid sizes (one per state)",
                       list(self.config.sizes))
        self.plant = plant
        if plant is not None and abs(plant.dt - problem.dt) > 1e-12 * problem.dt:
            raise fail("plant", f"a plant with dt = {problem.dt} (the problem's)", f"dt={plant.dt}")
        self.grid = RBFGrid(problem.state_low, problem.state_high, self.config.sizes,
                            periodic=problem.periodic)
        self.basis = StateActionBasis(self.grid, problem.actions)

    def run_size(self, duration: float = 600.0) -> RunSize:
        """Basis sizes and estimated memory of a run of ``duration`` seconds."""
        cfg = self.config
        snaps = int(duration / cfg.snapshot_interval) + 2
        return estimate_run_size(cfg.sizes, self.problem.n_actions, self.problem.ninputs,
                                 cfg.n_samples, snaps, self.algorithm == "monotone")

    # -- the policy: one immutable Policy object, replaced as a whole ------------------
    def publish(self, params: np.ndarray, last_step: int = -1) -> None:
        """Make the policy with ``params`` the current one (one assignment: safe
        across threads).

        ``last_step`` is the index of the last transition the policy was learned from.
        """
        self._current = Published(self.make_policy(params), last_step)

    @property
    def current(self) -> Published:
        """The current policy and the last transition it was learned from."""
        return self._current

    @property
    def policy(self) -> Policy:
        """The current policy."""
        return self._current.policy

    # -- what the two algorithms define ------------------------------------------------
    def make_policy(self, params: np.ndarray) -> Policy:
        """The learner's kind of :class:`~lqrl.policies.Policy` with parameters ``params``."""
        raise NotImplementedError

    def _init_policy(self, rng: np.random.Generator) -> None:
        """Set up the initial policy (and anything drawn from ``rng``)."""
        raise NotImplementedError

    def improve(self, theta: np.ndarray, policy: Policy) -> np.ndarray:
        """Parameters of the policy improved from ``Q̂ = φ^T θ`` (line 11)."""
        raise NotImplementedError

    def _lqr_samples(self, rng: np.random.Generator) -> np.ndarray:
        """States at which the LQR seed is fitted (``init="lqr"``)."""
        prob = self.problem
        return rng.uniform(prob.state_low, prob.state_high,
                           size=(self.config.n_samples, prob.nstates))

    def _seed_policy(self, theta0: np.ndarray, samples: np.ndarray, design: LQRDesign) -> None:
        """Publish the LQR-seeded initial policy (``init="lqr"``)."""
        raise NotImplementedError

    def start(self, rng: np.random.Generator) -> LSTDQ:
        """Initial policy (lines 1) and accumulator (line 2), with the LQR seed if asked."""
        cfg, prob = self.config, self.problem
        self._init_policy(rng)
        acc = LSTDQ(self.basis, prob.gamma, cfg.regularization)
        if cfg.init == "lqr":
            samples = self._lqr_samples(rng)
            design = discounted_lqr(prob)
            theta0 = lqr_q_parameters(prob, design, self.grid, samples)
            acc.Gamma += cfg.init_weight * np.eye(self.basis.size)
            acc.z += cfg.init_weight * theta0.reshape(-1)
            self._seed_policy(theta0, samples, design)
        return acc

    def _extras(self) -> dict[str, Any]:
        return {}

    # -- the loop -----------------------------------------------------------------
    def learn(self, duration: float = 600.0, seed: int | np.random.Generator | None = 0,
              callback: Callable[[int, int], None] | None = None, *,
              asynchronous: bool = False, pace: float | None = None,
              checkpoint: Callable[[LearnerState], None] | None = None,
              checkpoint_every: float | None = None,
              resume: LearnerState | None = None) -> LearningResult:
        """Run the learner for ``duration`` seconds of simulated time.

        Parameters
        ----------
        duration : float
            Simulated interaction time (s), at least one trial.
        seed : int or numpy.random.Generator
            Source of all randomness of the run (initial states, exploration,
            improvement samples); the same seed gives the same result.
        callback : callable, optional
            Called as ``callback(steps_done, n_steps)`` at every snapshot, e.g.
            to drive a progress bar.
        asynchronous : bool
            Improve the policy on a worker thread while the control loop keeps
            acting with the last available policy (see :mod:`lqrl.learning.asynchronous`);
            not bit-for-bit reproducible, since it depends on thread timing.
        pace : float, optional
            Pace the loop at ``pace`` × real time (1.0: one step per sampling
            period of wall-clock time, as on a real plant); implies
            ``asynchronous``. The result's ``timing`` reports deadline misses
            and step latencies.
        checkpoint : callable, optional
            Called with the run's :class:`~lqrl.io.checkpoint.LearnerState` at the
            first trial start after every ``checkpoint_every`` seconds of
            simulated time (e.g. ``lambda s: save_state(s, path)``).
        checkpoint_every : float, optional
            Simulated seconds between checkpoints.
        resume : LearnerState, optional
            Continue the run saved in this state (same problem, configuration
            and ``duration``; ``seed`` is then ignored, the state holds the
            generator). The result equals that of the uninterrupted run.

        Returns
        -------
        LearningResult
        """
        cfg, prob = self.config, self.problem
        n_steps, trial, snap_every, every = self.validate_run(
            duration, asynchronous=asynchronous, pace=pace, checkpoint=checkpoint,
            checkpoint_every=checkpoint_every, resume=resume, callback=callback)
        rng = check_seed("seed", seed)
        seed_value = int(seed) if isinstance(seed, (int, np.integer)) else None
        plant = self.plant if self.plant is not None else prob.plant()
        own_plant = self.plant is None
        t0 = time.perf_counter()
        record = RunRecord()
        timing = None

        def result(steps: int) -> LearningResult:
            return LearningResult(
                algorithm=self.algorithm, times=np.asarray(record.times),
                params=np.stack(record.snaps), grid=self.grid, actions=np.asarray(prob.actions),
                input_low=prob.input_low, input_high=prob.input_high, seed=seed_value,
                wall_time_s=time.perf_counter() - t0, n_steps=steps,
                n_improvements=record.n_improvements, config=cfg, timing=timing,
                prototype=self.policy,
                **self._extras())

        try:
            with threadpool_limits(limits=1, user_api="blas"):
                if asynchronous or pace is not None:
                    timing = run_async(self, plant, rng, n_steps, trial, snap_every, callback,
                                       pace, record)
                else:
                    self._run(plant, rng, n_steps, trial, snap_every, callback, record,
                              checkpoint, every, resume)
        except PlantError as exc:            # keep what was learned until the failure
            if record.snaps:
                exc.partial_result = result(record.steps_done)
            raise
        finally:
            if own_plant:
                plant.close()
        if n_steps % snap_every:             # the final policy is always a snapshot
            record.snapshot(n_steps * prob.dt, self.policy.parameters)
        return result(n_steps)

    def validate_run(self, duration: float, *, asynchronous: bool = False,
                     pace: float | None = None, checkpoint: Callable | None = None,
                     checkpoint_every: float | None = None, resume: LearnerState | None = None,
                     callback: Callable | None = None) -> tuple[int, int, int, int | None]:
        """Check the arguments of :meth:`learn` without running anything.

        Lets a caller refuse a bad run before it writes anything; :meth:`learn`
        calls it first.

        Returns
        -------
        n_steps, trial, snap_every, checkpoint_steps
            Steps of the run, of a trial, between snapshots and between
            checkpoints (None without checkpoints).
        """
        cfg, dt = self.config, self.problem.dt
        duration = check_positive("duration", duration)
        if pace is not None:
            check_positive("pace", pace)
        if callback is not None and not callable(callback):
            raise fail("callback", "a callable callback(steps_done, n_steps)", callback)
        n_steps = round(duration / dt)
        trial = round(cfg.trial_length / dt)
        if trial < 1:
            raise fail("config.trial_length", f"at least one sampling period ({dt} s)",
                       cfg.trial_length)
        snap_every = round(cfg.snapshot_interval / dt)
        if snap_every < 1:
            raise fail("config.snapshot_interval", f"at least one sampling period ({dt} s)",
                       cfg.snapshot_interval)
        if n_steps < trial:
            raise fail("duration", f"at least one trial ({cfg.trial_length} s)", duration)
        check_fits(self.run_size(duration), cfg.sizes, duration=duration)
        every = None
        if checkpoint is not None or checkpoint_every is not None or resume is not None:
            if asynchronous or pace is not None:
                raise fail("asynchronous", "a synchronous run for checkpoints and resume "
                           "(an asynchronous run depends on thread timing)", True)
        if checkpoint is not None and not callable(checkpoint):
            raise fail("checkpoint", "a callable taking a LearnerState", checkpoint)
        if checkpoint is not None or checkpoint_every is not None:
            if checkpoint_every is None:
                raise fail("checkpoint_every", "simulated seconds between checkpoints", None)
            if checkpoint is None:
                raise fail("checkpoint", "a callable taking a LearnerState", None)
            every = round(check_positive("checkpoint_every", checkpoint_every) / dt)
            if every < 1:
                raise fail("checkpoint_every", f"at least one sampling period ({dt} s)",
                           checkpoint_every)
        if resume is not None:
            if not isinstance(resume, LearnerState):
                raise fail("resume", "a LearnerState (lqrl.io.checkpoint.load_state)",
                           type(resume).__name__)
            if resume.algorithm != self.algorithm:
                raise fail("resume", f"a checkpoint of the {self.algorithm!r} algorithm",
                           resume.algorithm)
            if not 0 < resume.next_step < n_steps or resume.next_step % trial:
                raise fail("resume", f"a checkpoint at a trial start before step {n_steps}",
                           f"next_step={resume.next_step}")
        return n_steps, trial, snap_every, every

    def _run(self, plant: Plant, rng: np.random.Generator, n_steps: int, trial: int,
             snap_every: int, callback: Callable[[int, int], None] | None,
             record: RunRecord, checkpoint: Callable[[LearnerState], None] | None = None,
             every: int | None = None, resume: LearnerState | None = None) -> None:
        """The loop of Algorithms 1/2; snapshots and improvements go to ``record``.

        Random draws, in this order: the learner's own (the improvement samples
        of Algorithm 2), then per trial the initial state
        (``rng.uniform(low, high)``), ``trial`` uniform numbers for the ε-tests
        and ``trial`` exploratory action indices (``rng.integers``).
        """
        cfg, prob = self.config, self.problem
        dt = prob.dt
        eps0, decay = exploration_schedule(cfg, dt)
        k_theta = cfg.k_theta
        n = prob.nstates
        pending: list[Segment] = []          # the transitions since the last improvement
        if resume is None:
            acc = self.start(rng)
            steps = self._stepper(plant)
            record.snapshot(0.0, self.policy.parameters)
            first = 0
        else:
            acc = self._restore(resume, rng, record)
            steps = self._stepper(plant)
            pending = self._restore_pending(resume, steps)
            first = resume.next_step
        for start in range(first, n_steps, trial):
            if checkpoint is not None and every and start > first and (
                    start // every > (start - trial) // every):
                checkpoint(self._capture(rng, acc, _block(pending, n), start, record))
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
                    x, segment = steps(self.policy, x, explore[i:j], random_actions[i:j])  # l. 5-6
                except PlantError as exc:
                    record.steps_done = k + getattr(exc, "steps_in_segment", 0)
                    raise
                pending.append(segment)
                k = stop
                if k - 1 == improve_at:
                    record.steps_done = k - 1     # as counted if lines 7-8 find a bad state
                    policy = self.policy
                    self.accumulate(acc, _block(pending, n), policy, k - 1)   # lines 7-8
                    pending = []
                    self.publish(self.improve(acc.solve(), policy))   # lines 10-11
                    record.n_improvements += 1
                record.steps_done = k
                if k % snap_every == 0:
                    record.snapshot(k * dt, self.policy.parameters)
                    if callback is not None:
                        callback(k, n_steps)
        check_finite_transitions(_block(pending, n).x_next,
                                 n_steps - 1)   # the tail after the last improvement

    # -- checkpoints -----------------------------------------------------------------
    def _capture(self, rng: np.random.Generator, acc: LSTDQ, pending: Segment, start: int,
                 record: RunRecord) -> LearnerState:
        """The full state at the start of the trial beginning at step ``start``."""
        return LearnerState(
            algorithm=self.algorithm, next_step=start, rng_state=rng.bit_generator.state,
            gamma_matrix=acc.Gamma.copy(), z=acc.z.copy(), n_transitions=acc.n_transitions,
            params=self.policy.parameters.copy(), params_last_step=self._current.last_step,
            pending_x=pending.x, pending_a=pending.a.astype(int),
            pending_x_next=pending.x_next, times=list(record.times),
            snaps=np.stack(record.snaps), n_improvements=record.n_improvements,
            steps_done=record.steps_done, extras=self._capture_extras())

    def _stepper(self, plant: Plant) -> PythonSteps | CompiledSteps:
        prob = self.problem
        return make_stepper(plant, self.policy, self.grid, prob.actions, prob.input_low,
                            prob.input_high, self.config.compiled)

    def _restore(self, state: LearnerState, rng: np.random.Generator,
                 record: RunRecord) -> LSTDQ:
        """Undo :meth:`_capture`: the generator, the accumulator, the policy, the record."""
        rng.bit_generator.state = state.rng_state
        acc = LSTDQ(self.basis, self.problem.gamma, self.config.regularization)
        if state.gamma_matrix.shape != acc.Gamma.shape:
            raise fail("resume", f"a checkpoint with {acc.Gamma.shape[0]} basis functions",
                       f"{state.gamma_matrix.shape[0]}")
        acc.Gamma[...] = state.gamma_matrix
        acc.z[...] = state.z
        acc.n_transitions = state.n_transitions
        self._restore_extras(state.extras)
        self.publish(np.array(state.params, dtype=float), state.params_last_step)
        record.times[:] = state.times
        record.snaps[:] = list(state.snaps)
        record.n_improvements, record.steps_done = state.n_improvements, state.steps_done
        return acc

    def _restore_pending(self, state: LearnerState,
                         steps: PythonSteps | CompiledSteps) -> list[Segment]:
        """The checkpoint's pending block, its LSTD-Q features recomputed by ``steps``
        as its loop computed them (so the resumed run adds the same numbers to ``Γ``)."""
        if not len(state.pending_a):
            return []
        n = self.problem.nstates
        x = np.asarray(state.pending_x, dtype=float).reshape(-1, n)
        x_next = np.asarray(state.pending_x_next, dtype=float).reshape(-1, n)
        a = np.asarray(state.pending_a, dtype=np.int64).reshape(-1)
        return [Segment(x, a, x_next, steps.features(self.policy, x, x_next))]

    def _capture_extras(self) -> dict[str, Any]:
        return {}

    def _restore_extras(self, extras: dict[str, Any]) -> None:
        pass

    def accumulate(self, acc: LSTDQ, block: Segment, policy: Policy, last_step: int) -> None:
        """Lines 7-8 for a block of transitions made under ``policy``;
        ``last_step`` is the step index of the block's last transition."""
        check_finite_transitions(block.x_next, last_step)
        r = self.problem.reward(block.x, self.problem.actions[block.a])
        if block.features is not None:                 # from the compiled loop
            phi_x, phi_next, a_next = block.features
        else:
            phi = self.grid(np.concatenate([block.x, block.x_next]))   # one evaluation
            phi_x, phi_next = phi[:len(block.x)], phi[len(block.x):]
            a_next = policy.action_index_at_features(phi_next, block.x_next)
        acc.add(phi_x, block.a, r, phi_next, a_next)
