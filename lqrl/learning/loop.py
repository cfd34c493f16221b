"""The learner of online LSPI, shared by Algorithms 1 and 2.

:class:`OnlineLearner` holds what a run learns with -- the RBF grid, the
state-action basis, the current :class:`~lqrl.policies.Policy` -- and the
operations the loop's executors (:mod:`lqrl.learning.executors`) call: the
start of a run, the LSTD-Q accumulation of a block of transitions (lines
7-8), the improvement (line 11), publishing a policy, and the capture and
restore of checkpoints. :meth:`OnlineLearner.learn` checks a run and hands it
to an executor. The two algorithms (:mod:`lqrl.learning.algorithms`) differ
only in the policy: greedy in ``Q̂`` (Algorithm 1) or a monotone RBF policy
fitted by a QP (Algorithm 2).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from lqrl._validation import check_positive, check_seed, fail
from lqrl.control.lqr import LQRDesign, discounted_lqr
from lqrl.errors import PlantError
from lqrl.io.checkpoint import LearnerState
from lqrl.learning.basis import RBFGrid, StateActionBasis
from lqrl.learning.callbacks import BaseCallback, RunInfo, checkpoint_steps, run_callbacks
from lqrl.learning.config import LSPIConfig, exploration_schedule
from lqrl.learning.decisions import HeldInputPlant, learner_problem
from lqrl.learning.executors import Asynchronous, Executor, RunPlan, Synchronous
from lqrl.learning.lstdq import LSTDQ
from lqrl.learning.results import LearningResult, RunRecord
from lqrl.learning.run_size import RunSize, check_fits, estimate_run_size
from lqrl.learning.seeding import lqr_q_parameters
from lqrl.learning.stepping import CompiledSteps, PythonSteps, Segment, make_stepper
from lqrl.learning.trials import Published, check_finite_transitions, trial_draws
from lqrl.plants.base import Plant
from lqrl.policies.base import Policy
from lqrl.problems.problem import Problem

__all__ = ["LSPIConfig", "LearningResult", "OnlineLearner", "Published", "RunRecord",
           "check_finite_transitions", "exploration_schedule", "trial_draws"]


class OnlineLearner:
    """The interaction loop shared by Algorithms 1 and 2 (subclassed by each)."""

    algorithm = ""

    def __init__(self, problem: Problem, config: LSPIConfig | None = None,
                 plant: Plant | None = None) -> None:
        if not isinstance(problem, Problem):
            raise fail("problem", "an lqrl.Problem", type(problem).__name__)
        #: The problem as given: what the run's policies are scored on
        #: (:attr:`problem` is the learner's own view of it, see ``hold``).
        self.scored_problem = problem
        self.problem = problem
        self.config = config or LSPIConfig()
        if len(self.config.sizes) != problem.nstates:
            raise fail("config.sizes", f"{problem.nstates} grid sizes (one per state)",
                       list(self.config.sizes))
        if plant is not None and abs(plant.dt - problem.dt) > 1e-12 * problem.dt:
            raise fail("plant", f"a plant with dt = {problem.dt} (the problem's)", f"dt={plant.dt}")
        # the learner's own view: its action levels, decisions every config.hold samples
        self.problem = problem = learner_problem(problem, self.config)
        if plant is not None and self.config.hold > 1:
            plant = HeldInputPlant(plant, self.config.hold)
        self.plant = plant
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
    @property
    def param_shape(self) -> tuple[int, int]:
        """Shape of the policy parameters."""
        raise NotImplementedError

    def make_policy(self, params: np.ndarray) -> Policy:
        """The learner's kind of :class:`~lqrl.policies.Policy` with parameters ``params``."""
        raise NotImplementedError

    def _init_policy(self, rng: np.random.Generator) -> None:
        """Set up the initial policy (and anything drawn from ``rng``)."""
        raise NotImplementedError

    def improvement_qp_ms(self) -> float | None:
        """The QP solve time (ms) of the last improvement (None: no QP, Algorithm 1)."""
        return None

    def improve(self, theta: np.ndarray, policy: Policy) -> np.ndarray:
        """Parameters of the policy improved from ``Q̂ = φ^T θ`` (line 11).

        Parameters
        ----------
        theta : ndarray
            The Q-function parameters of the last LSTD-Q solve.
        policy : Policy
            The policy that was evaluated.

        """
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
              callback: BaseCallback | list | Callable[[int, int], Any] | None = None, *,
              executor: Executor | None = None,
              checkpoint: Callable[[LearnerState], None] | None = None,
              checkpoint_every: float | None = None,
              resume: LearnerState | None = None,
              asynchronous: bool = False, pace: float | None = None) -> LearningResult:
        """Run the learner for ``duration`` seconds of simulated time.

        Parameters
        ----------
        duration : float
            Simulated interaction time (s), at least one trial.
        seed : int or numpy.random.Generator
            Source of all randomness of the run (initial states, exploration,
            improvement samples); the same seed gives the same result.
        callback : BaseCallback, list or callable, optional
            Told of the run's events (:mod:`lqrl.learning.callbacks`): a
            :class:`~lqrl.learning.callbacks.BaseCallback` (its
            ``on_snapshot`` returning False stops the run there, with the
            result so far), a list of them (run in order), or a plain callable,
            called as ``callback(steps_done, n_steps)`` at every snapshot after
            the first, e.g. to drive a progress bar.
        executor : Executor, optional
            How the steps are made (:mod:`lqrl.learning.executors`): the
            paper's synchronous loop (default) or
            :class:`~lqrl.learning.executors.Asynchronous` improvement on a
            worker thread, optionally paced at a multiple of real time.
        checkpoint : callable, optional
            Called with the run's :class:`~lqrl.io.checkpoint.LearnerState` at the
            first trial start after every ``checkpoint_every`` seconds of
            simulated time (e.g. ``lambda s: save_state(s, path)``); shorthand
            for a :class:`~lqrl.learning.callbacks.CheckpointCallback` after
            ``callback``.
        checkpoint_every : float, optional
            Simulated seconds between checkpoints.
        resume : LearnerState, optional
            Continue the run saved in this state (same problem, configuration
            and ``duration``; ``seed`` is then ignored, the state holds the
            generator). The result equals that of the uninterrupted run (to
            rounding above :data:`~lqrl.learning.lstdq.ITERATIVE_SIZE` Q-function
            basis functions, where the first solve after a resume factors ``Γ``
            afresh instead of updating ``Γ⁻¹``).
        asynchronous, pace : bool, float
            Shorthands for ``executor=Asynchronous(pace)`` (``pace`` implies
            ``asynchronous``).

        Returns
        -------
        LearningResult
            Its snapshots end at ``duration``, or at the snapshot where the
            callback stopped the run (``n_steps`` then counts the steps made).
        """
        cfg, prob = self.config, self.problem
        executor = self._executor(executor, asynchronous, pace)
        plan = self.validate_run(duration, executor=executor, checkpoint=checkpoint,
                                 checkpoint_every=checkpoint_every, resume=resume,
                                 callback=callback)
        events = run_callbacks(callback, checkpoint, checkpoint_every)
        n_steps, snap_every = plan.n_steps, plan.snap_every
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

        info = RunInfo(learner=self, problem=self.scored_problem, config=cfg, dt=prob.dt,
                       n_steps=n_steps, snapshot_every=snap_every, trial=plan.trial,
                       first_step=0 if resume is None else resume.next_step,
                       reproducible=executor.reproducible)
        try:
            events.init_callback(info)
            events.on_training_start(info)
            with threadpool_limits(limits=1, user_api="blas"):
                timing = executor.run(self, plant, rng, plan, record, events, resume)
            steps = record.steps_done
            if steps == n_steps and n_steps % snap_every:   # the final policy is a snapshot
                record.snapshot(n_steps * prob.dt, self.policy.parameters)
                events.on_snapshot(n_steps, self.policy)
            done = result(steps)
        except BaseException as exc:
            if isinstance(exc, PlantError) and record.snaps:   # keep what was learned
                exc.partial_result = result(record.steps_done)
            _end_quietly(events, exc)
            raise
        finally:
            if own_plant:
                plant.close()
        events.on_training_end(done)
        return done

    def validate_run(self, duration: float, *, executor: Executor | None = None,
                     asynchronous: bool = False, pace: float | None = None,
                     checkpoint: Callable | None = None,
                     checkpoint_every: float | None = None, resume: LearnerState | None = None,
                     callback: Callable | None = None) -> RunPlan:
        """Check the arguments of :meth:`learn` without running anything.

        Lets a caller refuse a bad run before it writes anything; :meth:`learn`
        calls it first.

        Returns
        -------
        RunPlan
            ``(n_steps, trial, snap_every, checkpoint_every)``: steps of the run,
            of a trial, between snapshots and between checkpoints (None
            without checkpoints).
        """
        cfg, dt = self.config, self.problem.dt
        executor = self._executor(executor, asynchronous, pace)
        duration = check_positive("duration", duration)
        events = run_callbacks(callback)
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
        if (checkpoint is not None or checkpoint_every is not None or resume is not None
                or events.needs_reproducible):
            if not executor.reproducible:
                raise fail("asynchronous", "a synchronous run for checkpoints and resume "
                           "(an asynchronous run depends on thread timing)", True)
        if checkpoint is not None and not callable(checkpoint):
            raise fail("checkpoint", "a callable taking a LearnerState", checkpoint)
        if checkpoint is not None or checkpoint_every is not None:
            if checkpoint_every is None:
                raise fail("checkpoint_every", "simulated seconds between checkpoints", None)
            if checkpoint is None:
                raise fail("checkpoint", "a callable taking a LearnerState", None)
            every = checkpoint_steps(checkpoint_every, dt)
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
        return RunPlan(n_steps, trial, snap_every, every)

    @staticmethod
    def _executor(executor: Executor | None, asynchronous: bool,
                  pace: float | None) -> Executor:
        """The executor of a run, from ``executor`` or its shorthands."""
        if executor is not None:
            if not isinstance(executor, Executor):
                raise fail("executor", "an lqrl.learning.executors.Executor",
                           type(executor).__name__)
            if asynchronous or pace is not None:
                raise fail("asynchronous/pace", "not given together with an executor",
                           (asynchronous, pace))
            return executor
        if not isinstance(asynchronous, bool):
            raise fail("asynchronous", "True or False", asynchronous)
        if asynchronous or pace is not None:
            return Asynchronous(pace)
        return Synchronous()

    # -- checkpoints -----------------------------------------------------------------
    def capture(self, rng: np.random.Generator, acc: LSTDQ, pending: Segment, start: int,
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

    def stepper(self, plant: Plant) -> PythonSteps | CompiledSteps:
        """The steps of a run on ``plant``: compiled where plant and policy allow."""
        prob = self.problem
        return make_stepper(plant, self.policy, self.grid, prob.actions, prob.input_low,
                            prob.input_high, self.config.compiled)

    def restore(self, state: LearnerState, rng: np.random.Generator,
                 record: RunRecord) -> LSTDQ:
        """Undo :meth:`capture`: the generator, the accumulator, the policy, the record.

        The checkpoint's arrays must fit this learner (names the field that does not).
        """
        n, n_act = self.problem.nstates, self.problem.n_actions
        if len(state.pending_a) and (np.shape(state.pending_x)[1:] != (n,)
                                     or int(np.max(state.pending_a)) >= n_act
                                     or int(np.min(state.pending_a)) < 0):
            raise fail("resume", f"pending transitions of {n} states and action indices in "
                       f"[0, {n_act})", f"shape {np.shape(state.pending_x)}, actions "
                       f"{int(np.min(state.pending_a))}..{int(np.max(state.pending_a))}")
        if not -1 <= state.params_last_step < state.next_step:
            raise fail("resume", f"params_last_step in [-1, {state.next_step})",
                       state.params_last_step)
        rng.bit_generator.state = state.rng_state
        acc = LSTDQ(self.basis, self.problem.gamma, self.config.regularization)
        if state.gamma_matrix.shape != acc.Gamma.shape:
            raise fail("resume", f"a checkpoint with {acc.Gamma.shape[0]} basis functions",
                       f"{state.gamma_matrix.shape[0]}")
        acc.Gamma[...] = state.gamma_matrix
        acc.z[...] = state.z
        acc.n_transitions = state.n_transitions
        self._restore_extras(state.extras)
        params = np.array(state.params, dtype=float)
        if params.shape != self.param_shape:
            raise fail("resume", f"a checkpoint with parameters of shape {self.param_shape}",
                       f"shape {params.shape}")
        self.publish(params, state.params_last_step)
        record.times[:] = state.times
        record.snaps[:] = list(state.snaps)
        record.n_improvements, record.steps_done = state.n_improvements, state.steps_done
        return acc

    def restore_pending(self, state: LearnerState,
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


def _end_quietly(events: BaseCallback, error: BaseException) -> None:
    """Tell ``events`` the run failed; an error of theirs is noted on ``error``, never
    put in its place."""
    try:
        events.on_training_end(None)
    except BaseException as close_error:   # any: error must not be replaced
        error.add_note(f"a callback also failed at the end of the run: {close_error!r}")
