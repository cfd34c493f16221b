"""Online LSPI (the paper's Algorithm 1) and online LSPI with monotone policies
(Algorithm 2).

Both learners share one interaction loop (:class:`_OnlineLearner`): ε-greedy
exploration with an exponential schedule, trials of fixed length from uniformly
random initial states, LSTD-Q accumulation of every transition, and a policy
improvement every ``K_θ`` transitions. They differ only in the policy: greedy
in ``Q̂`` (Algorithm 1, line 11) or a monotone RBF policy fitted by a QP
(Algorithm 2, line 11).

Within a block of ``K_θ`` transitions the policy does not change, so the
``Γ``/``z`` updates of line 7-8 of the block are accumulated in one batch just
before the block's improvement; this gives the same ``Γ`` as updating after
every transition (up to floating-point summation order), since ``Γ`` is only
read when it is solved.
"""

from __future__ import annotations

import bisect
import numbers
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import casadi
import numpy as np
from threadpoolctl import threadpool_limits

from lqrl._validation import check_int, check_positive, check_seed, check_sizes, fail
from lqrl.asynchronous import TimingReport, run_async
from lqrl.basis import RBFGrid, StateActionBasis
from lqrl.checkpoint import LearnerState
from lqrl.errors import PlantError, SolverError
from lqrl.improvement import DEFAULT_QP_SOLVER, MonotonePolicyFit
from lqrl.lqr import discounted_lqr
from lqrl.lqr_init import lqr_policy_targets, lqr_q_parameters
from lqrl.lstdq import LSTDQ
from lqrl.plants.base import Plant
from lqrl.policies import (
    GreedyQPolicy,
    MonotoneRBFPolicy,
    _check_delta,
    nearest_action,
    region_mask,
)
from lqrl.problem import Problem
from lqrl.resources import RunSize, check_fits, estimate_run_size

__all__ = ["LSPIConfig", "LearningResult", "MonotoneOnlineLSPI", "OnlineLSPI",
           "exploration_schedule"]


@dataclass(frozen=True)
class LSPIConfig:
    """Settings of an online LSPI run; the defaults are the paper's (Sec. IV-B).

    Attributes
    ----------
    sizes : tuple of int
        RBF grid sizes per state dimension (9×9).
    k_theta : int
        Transitions between two policy improvements (K_θ = 100).
    regularization : float
        ``Γ`` starts as this multiple of the identity (δ = 0.001).
    epsilon0 : float
        Initial exploration probability (1).
    epsilon_final : float
        Exploration probability reached at ``epsilon_final_time`` (0.1).
    epsilon_final_time : float
        Simulated time (s) at which ``epsilon_final`` is reached (200 s).
    trial_length : float
        Length of a learning trial (1.5 s); each starts from a uniformly random state.
    snapshot_interval : float
        Simulated time (s) between two policy snapshots (5 s).
    n_samples : int
        State samples for the monotone policy improvement (N_s = 1000).
    qp_solver : str
        CasADi conic plugin for the monotone improvement (qpOASES).
    init : {"zero", "lqr"}
        Initial policy: the paper's (ϑ = 0, θ = 0), or seeded from the saturated
        discounted LQR policy, on the policy and the Q-function side (see
        :mod:`lqrl.lqr_init`).
    init_weight : float
        Weight ``λ`` of the LQR Q-function prior in LSTD-Q (``init="lqr"`` only).
    """

    sizes: tuple[int, ...] = (9, 9)
    k_theta: int = 100
    regularization: float = 1e-3
    epsilon0: float = 1.0
    epsilon_final: float = 0.1
    epsilon_final_time: float = 200.0
    trial_length: float = 1.5
    snapshot_interval: float = 5.0
    n_samples: int = 1000
    qp_solver: str = DEFAULT_QP_SOLVER
    init: str = "zero"
    init_weight: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "sizes", check_sizes("sizes", self.sizes))
        check_int("k_theta", self.k_theta, 1)
        check_positive("regularization", self.regularization)
        for name in ("epsilon0", "epsilon_final"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not 0.0 <= v <= 1.0:
                raise fail(name, "a probability in [0, 1]", v)
            object.__setattr__(self, name, float(v))
        if self.epsilon_final > 0 and self.epsilon0 == 0:
            raise fail("epsilon0", "a probability > 0 when epsilon_final > 0", self.epsilon0)
        if self.epsilon_final == 0 and self.epsilon0 > 0:
            raise fail("epsilon_final", "a probability > 0 (an exponential decay never reaches "
                       "0; set epsilon0 = 0 for no exploration)", self.epsilon_final)
        check_positive("epsilon_final_time", self.epsilon_final_time)
        check_positive("trial_length", self.trial_length)
        check_positive("snapshot_interval", self.snapshot_interval)
        check_int("n_samples", self.n_samples, 1)
        if not isinstance(self.qp_solver, str):
            raise fail("qp_solver", "a CasADi conic plugin name", self.qp_solver)
        if self.init not in ("zero", "lqr"):
            raise fail("init", "'zero' or 'lqr'", self.init)
        check_positive("init_weight", self.init_weight)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        d = asdict(self)
        d["sizes"] = list(self.sizes)
        return d


def exploration_schedule(config: LSPIConfig, dt: float) -> tuple[float, float]:
    """``(ε_0, ρ)`` with ``ε_k = ε_0 ρ^k``, so that ``ε`` reaches ``epsilon_final``
    at ``epsilon_final_time`` (an exponential decay per sample)."""
    if config.epsilon_final == 0 or config.epsilon0 == 0:
        return config.epsilon0, 0.0
    steps = config.epsilon_final_time / dt
    return config.epsilon0, (config.epsilon_final / config.epsilon0) ** (1.0 / steps)


@dataclass
class LearningResult:
    """What a learning run returns.

    Attributes
    ----------
    algorithm : str
        ``"monotone"`` or ``"online"``.
    times : ndarray, shape (S,)
        Simulated times (s) of the snapshots, starting at 0.
    params : ndarray, shape (S, P, N)
        Policy parameters at each snapshot: ϑ (P = ninputs) for ``monotone``,
        θ as (P = n_actions, N) for ``online``.
    grid : RBFGrid
        The RBF grid of the policy / Q-function.
    actions : ndarray
        Discrete actions.
    input_low, input_high : ndarray
        Input bounds.
    seed : int or None
        The seed the run was given (None when a Generator was passed).
    wall_time_s : float
        Wall-clock time of :meth:`learn`.
    n_steps, n_improvements : int
        Transitions simulated and policy improvements made.
    qp : dict
        QP solve-time summary (monotone only; empty for ``online``).
    qp_solve_ms : ndarray
        Every QP solve time in ms, in order (monotone only; empty for ``online``).
    delta_mon : ndarray or None
        The monotonicity directions used (monotone only).
    timing : TimingReport or None
        Improvement lags and step latencies of an asynchronous / real-time run.
    config : LSPIConfig
    """

    algorithm: str
    times: np.ndarray
    params: np.ndarray
    grid: RBFGrid
    actions: np.ndarray
    input_low: np.ndarray
    input_high: np.ndarray
    seed: int | None
    wall_time_s: float
    n_steps: int
    n_improvements: int
    config: LSPIConfig
    qp: dict[str, Any] = field(default_factory=dict)
    qp_solve_ms: np.ndarray = field(default_factory=lambda: np.zeros(0))
    delta_mon: np.ndarray | None = None
    timing: TimingReport | None = None

    def policy(self, index: int = -1) -> GreedyQPolicy | MonotoneRBFPolicy:
        """The policy of snapshot ``index`` (default the last)."""
        p = self.params[index]
        if self.algorithm == "monotone":
            return MonotoneRBFPolicy(self.grid, p, self.input_low, self.input_high, self.actions)
        return GreedyQPolicy(StateActionBasis(self.grid, self.actions), p)


@dataclass
class RunRecord:
    """What a run has produced so far (kept when a plant fails mid-run)."""

    times: list[float] = field(default_factory=list)
    snaps: list[np.ndarray] = field(default_factory=list)
    n_improvements: int = 0
    steps_done: int = 0

    def snapshot(self, t: float, params: np.ndarray) -> None:
        """Record a copy of the policy parameters at simulated time ``t``."""
        self.times.append(t)
        self.snaps.append(params.copy())


def trial_draws(rng: np.random.Generator, plant: Plant, problem: Problem, start: int,
                trial: int, eps0: float, decay: float) -> tuple[np.ndarray, list[int], list[bool]]:
    """Start the trial beginning at step ``start``: reset the plant and draw its randomness.

    The draws, in this order, are the convention that makes a seed reproduce a
    run: the initial state ``rng.uniform(low, high)``, ``trial`` uniform numbers
    for the ε-tests (``ε_k = ε_0 ρ^k``), ``trial`` exploratory action indices.

    Returns
    -------
    x0, random_actions, explore
    """
    x = plant.reset(rng.uniform(problem.state_low, problem.state_high))
    coins = rng.random(trial)
    random_actions = rng.integers(problem.n_actions, size=trial).tolist()
    explore = (coins < eps0 * decay ** np.arange(start, start + trial)).tolist()
    return x, random_actions, explore


def check_finite_transitions(next_states: list[np.ndarray], last_step: int) -> None:
    """Raise a :class:`~lqrl.errors.PlantError` for the first non-finite next state.

    ``next_states`` are the states returned by the plant at the steps
    ``last_step - len + 1 ... last_step``. Checked once per block, not per step.
    """
    if not next_states:
        return
    arr = np.asarray(next_states, dtype=float)
    finite = np.isfinite(arr).all(axis=1)
    if not finite.all():
        i = int(np.argmin(finite))
        k = last_step - len(next_states) + 1 + i
        raise PlantError(f"plant returned the non-finite state {arr[i].tolist()} at step {k}; "
                         "the run stops and keeps its data so far in the error's "
                         "partial_result")


class _OnlineLearner:
    """The interaction loop shared by Algorithms 1 and 2."""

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
        self.grid = RBFGrid(problem.state_low, problem.state_high, self.config.sizes)
        self.basis = StateActionBasis(self.grid, problem.actions)

    def run_size(self, duration: float = 600.0) -> RunSize:
        """Basis sizes and estimated memory of a run of ``duration`` seconds."""
        cfg = self.config
        snaps = int(duration / cfg.snapshot_interval) + 2
        return estimate_run_size(cfg.sizes, self.problem.n_actions, self.problem.ninputs,
                                 cfg.n_samples, snaps, self.algorithm == "monotone")

    # -- the policy: one immutable parameter array, replaced as a whole ---------------
    def _publish(self, params: np.ndarray, last_step: int = -1) -> None:
        """Make ``params`` the current policy (one assignment: safe across threads).

        ``last_step`` is the index of the last transition the policy was learned from.
        """
        self._current = (params, self.grid.augment(params), last_step)

    def _params(self) -> np.ndarray:
        """The current policy parameters (not to be modified)."""
        return self._current[0]

    # -- hooks for the two algorithms ---------------------------------------------
    def _init_policy(self, rng: np.random.Generator) -> None:
        """Set up the initial policy (and anything drawn from ``rng``)."""
        raise NotImplementedError

    def _act(self, x: np.ndarray) -> int:
        """Greedy discrete action index of the current policy at one state."""
        raise NotImplementedError

    def _act_batch(self, phi: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Discrete action indices of the policy ``params`` at RBF values ``phi`` (M, N)."""
        raise NotImplementedError

    def _improved(self, theta: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Parameters of the policy improved from ``Q̂ = φ^T θ`` (line 11)."""
        raise NotImplementedError

    def _lqr_samples(self, rng: np.random.Generator) -> np.ndarray:
        """States at which the LQR seed is fitted (``init="lqr"``)."""
        prob = self.problem
        return rng.uniform(prob.state_low, prob.state_high,
                           size=(self.config.n_samples, prob.nstates))

    def _seed_policy(self, theta0: np.ndarray, samples: np.ndarray) -> None:
        """Publish the LQR-seeded initial policy (``init="lqr"``)."""
        raise NotImplementedError

    def _start(self, rng: np.random.Generator) -> LSTDQ:
        """Initial policy (lines 1) and accumulator (line 2), with the LQR seed if asked."""
        cfg, prob = self.config, self.problem
        self._init_policy(rng)
        acc = LSTDQ(self.basis, prob.gamma, cfg.regularization)
        if cfg.init == "lqr":
            samples = self._lqr_samples(rng)
            theta0 = lqr_q_parameters(prob, discounted_lqr(prob), self.grid, samples)
            acc.Gamma += cfg.init_weight * np.eye(self.basis.size)
            acc.z += cfg.init_weight * theta0.reshape(-1)
            self._seed_policy(theta0, samples)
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
            acting with the last available policy (see :mod:`lqrl.asynchronous`);
            not bit-for-bit reproducible, since it depends on thread timing.
        pace : float, optional
            Pace the loop at ``pace`` × real time (1.0: one step per sampling
            period of wall-clock time, as on a real plant); implies
            ``asynchronous``. The result's ``timing`` reports deadline misses
            and step latencies.
        checkpoint : callable, optional
            Called with the run's :class:`~lqrl.checkpoint.LearnerState` at the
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
        duration = check_positive("duration", duration)
        if pace is not None:
            pace = check_positive("pace", pace)
        dt = prob.dt
        n_steps = round(duration / dt)
        trial = round(cfg.trial_length / dt)
        if trial < 1:
            raise fail("config.trial_length", f"at least one sampling period ({dt} s)",
                       cfg.trial_length)
        if round(cfg.snapshot_interval / dt) < 1:
            raise fail("config.snapshot_interval", f"at least one sampling period ({dt} s)",
                       cfg.snapshot_interval)
        if n_steps < trial:
            raise fail("duration", f"at least one trial ({cfg.trial_length} s)", duration)
        check_fits(self.run_size(duration), cfg.sizes)
        snap_every = round(cfg.snapshot_interval / dt)
        rng = check_seed("seed", seed)
        seed_value = int(seed) if isinstance(seed, (int, np.integer)) else None
        every = None
        if checkpoint is not None or checkpoint_every is not None or resume is not None:
            if asynchronous or pace is not None:
                raise fail("asynchronous", "a synchronous run for checkpoints and resume "
                           "(an asynchronous run depends on thread timing)", True)
        if checkpoint is not None:
            every = round(check_positive("checkpoint_every", checkpoint_every or 0.0) / dt)
        if resume is not None:
            if resume.algorithm != self.algorithm:
                raise fail("resume", f"a checkpoint of the {self.algorithm!r} algorithm",
                           resume.algorithm)
            if not 0 < resume.next_step < n_steps or resume.next_step % trial:
                raise fail("resume", f"a checkpoint at a trial start before step {n_steps}",
                           f"next_step={resume.next_step}")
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
            record.snapshot(n_steps * dt, self._params())
        return result(n_steps)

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
        actions, k_theta = prob.actions, cfg.k_theta
        xs: list[np.ndarray] = []
        xn: list[np.ndarray] = []
        aa: list[int] = []
        if resume is None:
            acc = self._start(rng)
            record.snapshot(0.0, self._params())
            first = 0
        else:
            acc, xs, aa, xn = self._restore(resume, rng, record)
            first = resume.next_step
        act = self._act
        for start in range(first, n_steps, trial):
            if checkpoint is not None and every and start > first and (
                    start // every > (start - trial) // every):
                checkpoint(self._capture(rng, acc, xs, aa, xn, start, record))
            x, random_actions, explore = trial_draws(rng, plant, prob, start, trial, eps0,
                                                     decay)       # line 3, per trial
            for i in range(min(trial, n_steps - start)):
                k = start + i
                a = random_actions[i] if explore[i] else act(x)   # line 5
                x_next = plant.step(actions[a])                    # line 6
                xs.append(x)
                xn.append(x_next)
                aa.append(a)
                x = x_next
                if k and k % k_theta == 0:                         # line 9: k = (l+1) K_theta
                    params = self._params()
                    self._accumulate(acc, xs, aa, xn, params, k)   # lines 7-8 of the block
                    xs, xn, aa = [], [], []
                    self._publish(self._improved(acc.solve(), params))   # lines 10-11
                    record.n_improvements += 1
                record.steps_done = k + 1
                if (k + 1) % snap_every == 0:
                    record.snapshot((k + 1) * dt, self._params())
                    if callback is not None:
                        callback(k + 1, n_steps)
        check_finite_transitions(xn, n_steps - 1)   # the tail after the last improvement

    # -- checkpoints -----------------------------------------------------------------
    def _capture(self, rng: np.random.Generator, acc: LSTDQ, xs: list[np.ndarray],
                 aa: list[int], xn: list[np.ndarray], start: int,
                 record: RunRecord) -> LearnerState:
        """The full state at the start of the trial beginning at step ``start``."""
        n = self.problem.nstates
        return LearnerState(
            algorithm=self.algorithm, next_step=start, rng_state=rng.bit_generator.state,
            gamma_matrix=acc.Gamma.copy(), z=acc.z.copy(), n_transitions=acc.n_transitions,
            params=self._params().copy(), params_last_step=self._current[2],
            pending_x=np.asarray(xs, dtype=float).reshape(-1, n),
            pending_a=np.asarray(aa, dtype=int), pending_x_next=np.asarray(
                xn, dtype=float).reshape(-1, n),
            times=list(record.times), snaps=np.stack(record.snaps),
            n_improvements=record.n_improvements, steps_done=record.steps_done,
            extras=self._capture_extras())

    def _restore(self, state: LearnerState, rng: np.random.Generator, record: RunRecord,
                 ) -> tuple[LSTDQ, list[np.ndarray], list[int], list[np.ndarray]]:
        """Undo :meth:`_capture`: the accumulator, the pending block, the record."""
        rng.bit_generator.state = state.rng_state
        acc = LSTDQ(self.basis, self.problem.gamma, self.config.regularization)
        if state.gamma_matrix.shape != acc.Gamma.shape:
            raise fail("resume", f"a checkpoint with {acc.Gamma.shape[0]} basis functions",
                       f"{state.gamma_matrix.shape[0]}")
        acc.Gamma[...] = state.gamma_matrix
        acc.z[...] = state.z
        acc.n_transitions = state.n_transitions
        self._restore_extras(state.extras)
        self._publish(np.array(state.params, dtype=float), state.params_last_step)
        record.times[:] = state.times
        record.snaps[:] = list(state.snaps)
        record.n_improvements, record.steps_done = state.n_improvements, state.steps_done
        return (acc, list(state.pending_x), [int(a) for a in state.pending_a],
                list(state.pending_x_next))

    def _capture_extras(self) -> dict[str, Any]:
        return {}

    def _restore_extras(self, extras: dict[str, Any]) -> None:
        pass

    def _accumulate(self, acc: LSTDQ, xs: list[np.ndarray], aa: list[int],
                    xn: list[np.ndarray], params: np.ndarray, last_step: int) -> None:
        """Lines 7-8 for a block of transitions made under the policy ``params``;
        ``last_step`` is the step index of the block's last transition."""
        check_finite_transitions(xn, last_step)
        x, a = np.asarray(xs), np.asarray(aa)
        r = self.problem.reward(x, self.problem.actions[a])
        phi_next = self.grid(np.asarray(xn))
        acc.add(self.grid(x), a, r, phi_next, self._act_batch(phi_next, params))


class OnlineLSPI(_OnlineLearner):
    """Online LSPI with ε-greedy exploration (the paper's Algorithm 1).

    The policy is greedy in ``Q̂(x, a) = φ^T(x, a) θ`` with ties going to the
    first action, so with ``θ = 0`` it applies the first action everywhere.

    Parameters
    ----------
    problem : Problem
    config : LSPIConfig, optional
    plant : Plant, optional
        The system to learn on; default a :class:`~lqrl.plants.LinearPlant`
        of ``problem``.
    """

    algorithm = "online"

    def _init_policy(self, rng: np.random.Generator) -> None:
        self._publish(np.zeros((self.basis.n_actions, self.grid.size)))

    def _act(self, x: np.ndarray) -> int:
        return int(np.argmax(self.grid.contract(x, self._current[1])))

    def _act_batch(self, phi: np.ndarray, params: np.ndarray) -> np.ndarray:
        return np.argmax(phi @ params.T, axis=1)

    def _improved(self, theta: np.ndarray, params: np.ndarray) -> np.ndarray:
        return theta.reshape(self.basis.n_actions, self.grid.size)

    def _seed_policy(self, theta0: np.ndarray, samples: np.ndarray) -> None:
        self._publish(np.array(theta0, dtype=float))


class MonotoneOnlineLSPI(_OnlineLearner):
    """Online LSPI with monotone RBF policies (the paper's Algorithm 2).

    Parameters
    ----------
    problem : Problem
    config : LSPIConfig, optional
    delta_mon : array_like, shape (ninputs, nstates), optional
        Monotonicity directions per input, entries in {-1, 0, +1}. Default:
        the signs of the problem's discounted LQR gain
        (:func:`lqrl.lqr.discounted_lqr`).
    plant : Plant, optional
    solver_options : dict, optional
        Options of the CasADi conic (see :class:`~lqrl.improvement.MonotonePolicyFit`).
    region : (array_like, array_like), optional
        ``(low, high)`` of a sub-box of the state space: monotonicity is then
        imposed only between RBF neighbours whose centres both lie inside it,
        widened by ``region_margin`` grid steps (regional monotonicity, the
        paper's conclusion). Default: everywhere.
    region_margin : float
        Grid steps by which the constrained set extends past ``region`` so that
        the policy is monotone inside the region itself (see
        :func:`lqrl.policies.region_mask`); 3 by default, 0 constrains only the
        centres inside the region.

    Notes
    -----
    While learning, the saturated policy action is quantized to the nearest
    discrete action (Algorithm 2, lines 5 and 7); exploratory actions are
    drawn uniformly from the discrete actions, since the Q-function only
    knows those. Evaluation uses the continuous saturated action.
    """

    algorithm = "monotone"

    def __init__(self, problem: Problem, config: LSPIConfig | None = None,
                 delta_mon: np.ndarray | None = None, plant: Plant | None = None,
                 solver_options: dict[str, Any] | None = None,
                 region: tuple[np.ndarray, np.ndarray] | None = None,
                 region_margin: float = 3.0) -> None:
        super().__init__(problem, config, plant)
        if delta_mon is None:
            delta_mon = discounted_lqr(problem).delta_mon
        self.delta_mon = _check_delta(delta_mon, problem.nstates, "delta_mon")
        if self.delta_mon.shape[0] != problem.ninputs:
            raise fail("delta_mon", f"{problem.ninputs} rows (one per input)", self.delta_mon)
        if self.config.n_samples < self.grid.size:
            raise fail("config.n_samples", f"at least {self.grid.size} (the number of RBFs)",
                       self.config.n_samples)
        if not casadi.has_conic(self.config.qp_solver):
            raise fail("config.qp_solver", "the name of an installed CasADi conic plugin "
                       "(e.g. 'qpoases')", self.config.qp_solver)
        self.solver_options = solver_options
        self.inside = None if region is None else region_mask(self.grid, *region,
                                                              margin=region_margin)

    def _init_policy(self, rng: np.random.Generator) -> None:
        prob = self.problem
        samples = rng.uniform(prob.state_low, prob.state_high,
                              size=(self.config.n_samples, prob.nstates))
        self._fit = MonotonePolicyFit(self.grid, self.delta_mon, samples, self.config.qp_solver,
                                      self.solver_options, self.inside)
        self._publish(np.zeros((prob.ninputs, self.grid.size)))
        self._init_levels()

    def _init_levels(self) -> None:
        prob = self.problem
        acts = prob.actions
        # one input with distinct levels: nearest level by bisection on the midpoints
        self._levels = None
        if prob.ninputs == 1:
            order = np.argsort(acts[:, 0], kind="stable")
            lv = acts[order, 0]
            self._levels = ((lv[:-1] + lv[1:]) / 2).tolist(), order.tolist()
            self._ulo, self._uhi = float(prob.input_low[0]), float(prob.input_high[0])

    def _quantize(self, raw: np.ndarray) -> np.ndarray:
        u = np.clip(raw, self.problem.input_low, self.problem.input_high)
        return nearest_action(u, self.problem.actions)

    def _act(self, x: np.ndarray) -> int:
        raw = self.grid.contract(x, self._current[1])
        if self._levels is None:
            return int(self._quantize(raw[None, :])[0])
        mids, order = self._levels
        u = min(max(float(raw[0]), self._ulo), self._uhi)
        i = bisect.bisect_left(mids, u)
        if i < len(mids) and u == mids[i]:   # exact tie: same rule as nearest_action
            return int(self._quantize(np.array([[u]]))[0])
        return order[i]

    def _act_batch(self, phi: np.ndarray, params: np.ndarray) -> np.ndarray:
        return self._quantize(phi @ params.T)

    def _lqr_samples(self, rng: np.random.Generator) -> np.ndarray:
        return self._fit.samples            # the improvement samples of eq. (12)

    def _seed_policy(self, theta0: np.ndarray, samples: np.ndarray) -> None:
        targets = lqr_policy_targets(self.problem, discounted_lqr(self.problem), samples)
        params, ok = self._fit.fit(targets, self._params())
        if not ok:
            why = self._fit.stats.messages[-1] if self._fit.stats.messages else "unknown"
            raise SolverError(f"init: the monotone fit of the LQR policy failed ({why})")
        self._publish(params)

    def _improved(self, theta: np.ndarray, params: np.ndarray) -> np.ndarray:
        q = self.basis.q_values(self._fit.phi, theta)
        targets = self.problem.actions[np.argmax(q, axis=1)]       # eq. (12) targets
        self._last_fit = (targets, params)
        return self._fit.fit(targets, params)[0]

    def _capture_extras(self) -> dict[str, Any]:
        st = self._fit.stats
        out: dict[str, Any] = {
            "samples": self._fit.samples, "qp_solve_ms": np.asarray(st.solve_ms),
            "qp_failures": st.failures, "qp_cold_restarts": st.cold_restarts,
            "qp_messages": list(st.messages)}
        last = getattr(self, "_last_fit", None)
        if last is not None:
            out["last_targets"], out["last_previous"] = last
        return out

    def _restore_extras(self, extras: dict[str, Any]) -> None:
        self._fit = MonotonePolicyFit(self.grid, self.delta_mon, extras["samples"],
                                      self.config.qp_solver, self.solver_options, self.inside)
        self._init_levels()
        if "last_targets" in extras:     # the same active set as before the interruption
            self._fit.fit(extras["last_targets"], extras["last_previous"])
            self._last_fit = (extras["last_targets"], extras["last_previous"])
        st = self._fit.stats
        st.solve_ms = [float(t) for t in extras["qp_solve_ms"]]
        st.failures = int(extras["qp_failures"])
        st.cold_restarts = int(extras["qp_cold_restarts"])
        st.messages = list(extras["qp_messages"])

    def _extras(self) -> dict[str, Any]:
        return {"qp": self._fit.stats.summary(), "delta_mon": self.delta_mon,
                "qp_solve_ms": np.asarray(self._fit.stats.solve_ms)}
