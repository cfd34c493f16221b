"""LQR-seeded learning that never publishes a worse controller: identify, redesign, guard.

A run of :class:`LQRRedesign` on a plant:

1. **Identification** (``identification_time`` seconds of plant time): trials
   of ``trial_length`` seconds from uniformly random states, acting with the
   seed (the saturated discounted LQR of the problem's model) and, with
   probability ``exploration`` per step, a uniformly random input of the box.
2. **Redesign**: the least-squares model of those transitions and its
   discounted LQR (:mod:`lqrl.control.identify`, certainty equivalence).
3. **Guard**: the redesigned LQR is published only if the paired rollouts of
   :func:`lqrl.evaluation.guard.guard` say it beats the seed on the plant. With
   ``coulomb=v`` the identification also fits Coulomb friction against the
   velocity state ``v``, with ``dead_zone=True`` an actuator dead zone, and
   the redesigned LQR plus the RBF fit of their compensation (``f sign(x_v)``,
   ``w sign(L x)``) is the next candidate, published only if it beats the
   incumbent in turn.
4. Optionally (``correction=True``), **the learned monotone RBF correction**
   seeded with the published gain: Algorithm 2 with an
   :class:`~lqrl.policies.LQRPlusRBFPolicy` for the rest of the duration, on
   the certainty-equivalent problem (the identified model gives the gain,
   ``δ_mon`` and the LQR Q-function prior); its final policy is published only
   if it passes the guard against the incumbent.

The run's result (:class:`RedesignResult`, a
:class:`~lqrl.learning.results.LearningResult`) returns the published policy as
its last snapshot, which is what is scored; it reports the identified model,
every guard decision and the plant seconds the guard used.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lqrl._validation import check_positive, check_seed, fail
from lqrl.control.identify import (
    IdentifiedModel,
    dead_zone_compensation,
    friction_compensation,
    identify,
    redesign_lqr,
)
from lqrl.control.lqr import discounted_lqr
from lqrl.errors import InvalidParameterError
from lqrl.evaluation.guard import GuardDecision, guard
from lqrl.learning.basis import RBFGrid
from lqrl.learning.callbacks import BaseCallback, ImprovementInfo, RunInfo, as_callback
from lqrl.learning.config import LSPIConfig
from lqrl.learning.results import LearningResult
from lqrl.learning.run_size import RunSize, estimate_run_size
from lqrl.learning.trials import check_finite_transitions
from lqrl.plants.base import Plant
from lqrl.plants.capabilities import SupportsBatchSteps
from lqrl.policies import LQRPlusRBFPolicy
from lqrl.problems.problem import Problem
from lqrl.redesign.config import RedesignConfig

__all__ = ["LQRRedesign", "RedesignConfig", "RedesignResult", "collect_transitions"]


@dataclass
class RedesignResult(LearningResult):
    """A :class:`~lqrl.learning.results.LearningResult` of an :class:`LQRRedesign` run.

    Its last snapshot is the published policy. Without the correction the
    result has that one snapshot (at the end of the run); with it, the
    correction run's snapshots (times counted from the start of the whole
    run), the last one replaced by the published policy.

    Attributes
    ----------
    seed_gain : ndarray
        The seed's gain (the model's discounted LQR).
    gain : ndarray
        The published policy's gain.
    model : IdentifiedModel or None
        The identified model (None if identification failed; see ``notes``).
    decisions : dict of str to GuardDecision
        ``"redesign"`` (redesigned LQR against the seed), ``"compensation"``
        (with the friction compensation, against the incumbent) and
        ``"correction"`` (the learned policy against the incumbent), where tested.
    published : str
        ``"seed"``, ``"redesign"``, ``"compensation"`` or ``"correction"``.
    identification_seconds : float
        Plant time of the identification trials.
    guard_plant_seconds : float
        Plant time of the guard's rollouts.
    notes : list of str
        Why a step did not happen (an identification that failed, say).
    """

    seed_gain: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    gain: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    model: IdentifiedModel | None = None
    decisions: dict[str, GuardDecision] = field(default_factory=dict)
    published: str = "seed"
    identification_seconds: float = 0.0
    guard_plant_seconds: float = 0.0
    notes: list[str] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """Plain-JSON summary of the redesign and the guard."""
        out: dict[str, Any] = {
            "published": self.published, "seed_gain": np.asarray(self.seed_gain).tolist(),
            "gain": np.asarray(self.gain).tolist(),
            "identification_seconds": self.identification_seconds,
            "guard_plant_seconds": self.guard_plant_seconds,
            "decisions": {k: d.to_dict() for k, d in self.decisions.items()},
            "notes": list(self.notes)}
        if self.model is not None:
            out["model"] = {"A": self.model.A.tolist(), "B": self.model.B.tolist(),
                            "c": self.model.c.tolist(),
                            "residual_rms": self.model.residual_rms.tolist(),
                            "n_used": self.model.n_used, "n_dropped": self.model.n_dropped}
        return out


def collect_transitions(problem: Problem, plant: Plant,
                        policy: Callable[[np.ndarray], np.ndarray], duration: float,
                        trial_length: float, exploration: float,
                        rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Transitions ``(x, u, x')`` of ``duration`` seconds of trials on ``plant``.

    Each trial of ``trial_length`` seconds (the last one shorter if need be)
    starts from a uniformly random state of the box; each step applies, with
    probability ``exploration``, a uniformly random input of the input box,
    else ``policy``'s input saturated to the box. The draws come first, in this
    order: every trial's initial state, the exploration coins of every step,
    the random inputs of every step. A plant that batch-steps
    (:class:`~lqrl.plants.capabilities.SupportsBatchSteps`) runs all trials at
    once; any other one trial after the other (``reset``, then ``step``). The
    transitions are the same either way, in trial order.
    """
    dt = problem.dt
    n_steps = max(1, round(duration / dt))
    trial = max(1, min(round(trial_length / dt), n_steps))
    n_trials = -(-n_steps // trial)
    n, m = problem.nstates, problem.ninputs
    starts = rng.uniform(problem.state_low, problem.state_high, size=(n_trials, n))
    coins = rng.random((n_trials, trial)) < exploration
    random_u = rng.uniform(problem.input_low, problem.input_high, size=(n_trials, trial, m))
    xs = np.empty((n_trials, trial, n))
    us = np.empty((n_trials, trial, m))
    xn = np.empty((n_trials, trial, n))

    def inputs(x: np.ndarray, k: int) -> np.ndarray:
        greedy = problem.saturate_input(np.asarray(policy(x), dtype=float).reshape(len(x), m))
        return np.where(coins[:len(x), k, None], random_u[:len(x), k], greedy)

    if isinstance(plant, SupportsBatchSteps):
        x = starts.copy()
        for k in range(trial):
            u = inputs(x, k)
            nxt = np.asarray(plant.batch_step(x, u, k * dt), dtype=float)
            check_finite_transitions(nxt, k)
            xs[:, k], us[:, k], xn[:, k] = x, u, nxt
            x = nxt
    else:
        for i in range(n_trials):
            x = np.asarray(plant.reset(starts[i]), dtype=float)
            for k in range(min(trial, n_steps - i * trial)):
                u = np.where(coins[i, k], random_u[i, k], problem.saturate_input(
                    np.asarray(policy(x[None, :]), dtype=float).reshape(m)))
                nxt = np.asarray(plant.step(u), dtype=float)
                xs[i, k], us[i, k], xn[i, k] = x, u, nxt
                x = nxt
    keep = np.arange(n_trials * trial) < n_steps           # the last trial's tail is unused
    return (xs.reshape(-1, n)[keep], us.reshape(-1, m)[keep], xn.reshape(-1, n)[keep])


class LQRRedesign:
    """Identify, redesign and guard (the module's run), optionally then learn a correction.

    Parameters
    ----------
    problem : Problem
        The model (its discounted LQR is the seed), the reward and the boxes.
    config : LSPIConfig, optional
        Trial length of the identification, and the settings of the correction
        run (its ``policy`` is set to ``"lqr+rbf"``); default
        ``LSPIConfig.for_problem(problem)``.
    redesign : RedesignConfig, optional
    plant : Plant, optional
        The system to learn on; default ``problem.plant()`` (closed after the run).
    """

    algorithm = "redesign"

    def __init__(self, problem: Problem, config: LSPIConfig | None = None,
                 redesign: RedesignConfig | None = None, plant: Plant | None = None) -> None:
        if not isinstance(problem, Problem):
            raise fail("problem", "an lqrl.Problem", type(problem).__name__)
        if config is None:
            config = LSPIConfig.for_problem(problem)
        if not isinstance(config, LSPIConfig):
            raise fail("config", "an LSPIConfig", type(config).__name__)
        if redesign is None:
            redesign = RedesignConfig()
        if not isinstance(redesign, RedesignConfig):
            raise fail("redesign", "a RedesignConfig", type(redesign).__name__)
        if len(config.sizes) != problem.nstates:
            raise fail("config.sizes", f"{problem.nstates} grid sizes (one per state)",
                       list(config.sizes))
        if plant is not None and abs(plant.dt - problem.dt) > 1e-12 * problem.dt:
            raise fail("plant", f"a plant with dt = {problem.dt} (the problem's)", f"dt={plant.dt}")
        if redesign.coulomb is not None and redesign.coulomb >= problem.nstates:
            raise fail("redesign.coulomb", f"a state index in [0, {problem.nstates})",
                       redesign.coulomb)
        self.problem, self.plant, self.redesign = problem, plant, redesign
        self.config = dataclasses.replace(config, policy="lqr+rbf")
        self.grid = RBFGrid(problem.state_low, problem.state_high, self.config.sizes,
                            periodic=problem.periodic)
        self.seed_design = discounted_lqr(problem)

    def _policy(self, gain: np.ndarray, params: np.ndarray | None = None) -> LQRPlusRBFPolicy:
        p = self.problem
        theta = np.zeros((p.ninputs, self.grid.size)) if params is None else params
        return LQRPlusRBFPolicy(self.grid, theta, gain, p.input_low, p.input_high, p.actions)

    def _split(self, duration: float) -> tuple[float, float]:
        """``(identification, correction)`` plant seconds of a run of ``duration``."""
        rd, trial = self.redesign, self.config.trial_length
        if not rd.correction:
            return (duration if rd.identification_time is None
                    else min(rd.identification_time, duration)), 0.0
        ident = rd.identification_time if rd.identification_time is not None else max(
            duration / 10, trial)
        ident = min(ident, duration)
        rest = duration - ident
        return ident, (rest if rest >= trial else 0.0)

    def run_size(self, duration: float = 600.0) -> RunSize:
        """Estimated memory of the correction run (a few transitions without it)."""
        cfg = self.config
        snaps = int(duration / cfg.snapshot_interval) + 2
        if not self.redesign.correction:
            n = round(duration / self.problem.dt) * (2 * self.problem.nstates
                                                     + self.problem.ninputs) * 8
            return RunSize(self.grid.size, 0, self.problem.ninputs * self.grid.size, n)
        return estimate_run_size(cfg.sizes, self.problem.n_actions, self.problem.ninputs,
                                 cfg.n_samples, snaps, True)

    def validate_run(self, duration: float, *, asynchronous: bool = False,
                     pace: float | None = None, checkpoint: Any = None,
                     checkpoint_every: float | None = None, resume: Any = None,
                     callback: Any = None, executor: Any = None) -> float:
        """Check the arguments of :meth:`learn` (the options it does not support by name)."""
        duration = check_positive("duration", duration)
        for name, value, default in (("asynchronous", asynchronous, False), ("pace", pace, None),
                                     ("checkpoint", checkpoint, None),
                                     ("checkpoint_every", checkpoint_every, None),
                                     ("resume", resume, None), ("executor", executor, None)):
            if value is not default and value != default:
                raise fail(name, f"{default} (an LQR redesign run is synchronous and is not "
                           "checkpointed)", value)
        if as_callback(callback).needs_reproducible:
            raise fail("callback", "callbacks without a CheckpointCallback (an LQR redesign "
                       "run is not checkpointed)", callback)
        if duration < self.problem.dt:
            raise fail("duration", f"at least one sampling period ({self.problem.dt} s)",
                       duration)
        return duration

    def learn(self, duration: float = 600.0, seed: int | np.random.Generator | None = 0,
              callback: BaseCallback | list | Callable[[int, int], Any] | None = None,
              **options: Any) -> RedesignResult:
        """Run for ``duration`` seconds of plant time (the guard's rollouts come on top).

        Parameters
        ----------
        duration : float
        seed : int or numpy.random.Generator
            Source of all randomness; the same seed gives the same result.
        callback : BaseCallback, list or callable, optional
            Told of the run's events (:mod:`lqrl.learning.callbacks`): every
            snapshot of the result -- the one after the identification (the
            policy published then) and, with the correction, those of the
            correction run (times counted from the start of the whole run; the
            last is replaced by the guard's choice afterwards) -- and the
            correction's improvements. A snapshot answered with False ends the
            correction run there (the guard then judges its policy so far). A
            plain callable is called as ``callback(steps_done, n_steps)`` at
            every snapshot.
        **options
            ``asynchronous``, ``pace``, ``checkpoint``, ``checkpoint_every``,
            ``resume``: refused unless at their defaults.

        Returns
        -------
        RedesignResult
        """
        duration = self.validate_run(duration, callback=callback, **options)
        events = as_callback(callback)
        rng = check_seed("seed", seed)
        seed_value = int(seed) if isinstance(seed, (int, np.integer)) else None
        prob, rd = self.problem, self.redesign
        plant = self.plant if self.plant is not None else prob.plant()
        t0 = time.perf_counter()
        ident_s, correct_s = self._split(duration)
        n_total = round(duration / prob.dt)
        seed_gain = self.seed_design.L
        seed_policy = self._policy(seed_gain)
        notes: list[str] = []
        decisions: dict[str, GuardDecision] = {}
        guard_s = 0.0
        trial = max(1, round(self.config.trial_length / prob.dt))
        run = RunInfo(learner=self, problem=prob, config=self.config, dt=prob.dt,
                      n_steps=n_total, trial=trial,
                      snapshot_every=max(1, round(self.config.snapshot_interval / prob.dt)))
        try:
            events.init_callback(run)
            events.on_training_start(run)
            x, u, xn = collect_transitions(prob, plant, seed_policy, ident_s,
                                           self.config.trial_length, rd.exploration, rng)
            model, incumbent, published = None, seed_policy, "seed"
            inc_returns = None
            gain, ce_problem = seed_gain, prob
            try:
                model = identify(prob, x, u, xn, affine=rd.affine, coulomb=rd.coulomb,
                                 dead_zone=rd.dead_zone)
                design = redesign_lqr(prob, model)
            except InvalidParameterError as exc:
                notes.append(f"no redesign: {exc}")
            else:
                candidate = self._policy(design.L)
                dec = self._guard(plant, incumbent, candidate, None)
                decisions["redesign"], guard_s = dec, guard_s + dec.plant_seconds
                inc_returns = dec.candidate_returns if dec.accepted else dec.incumbent_returns
                if dec.accepted:
                    incumbent, published, gain = candidate, "redesign", design.L
                    ce_problem = model.problem(prob)
                if model.coulomb is not None or model.dead_zone is not None:
                    samples = rng.uniform(prob.state_low, prob.state_high,
                                          size=(self.config.n_samples, prob.nstates))
                    parts = [friction_compensation(model, self.grid, samples),
                             dead_zone_compensation(model, self.grid, samples, design.L)]
                    theta = sum(p for p in parts if p is not None)
                    candidate = self._policy(design.L, theta)
                    dec = self._guard(plant, incumbent, candidate, inc_returns)
                    decisions["compensation"], guard_s = dec, guard_s + dec.plant_seconds
                    inc_returns = dec.candidate_returns if dec.accepted else dec.incumbent_returns
                    if dec.accepted:
                        incumbent, published, gain = candidate, "compensation", design.L
                        ce_problem = model.problem(prob)
            result_extra: dict[str, Any] = {}
            times, params = np.array([len(x) * prob.dt]), incumbent.parameters[None].copy()
            n_steps, n_impr = len(x), 0
            if correct_s <= 0:
                events.on_snapshot(len(x), incumbent)
            else:
                learned = self._correct(ce_problem, plant, correct_s, rng,
                                        _Offset(events, len(x)))
                final = learned.policy(-1)
                dec = self._guard(plant, incumbent, final, inc_returns)
                decisions["correction"], guard_s = dec, guard_s + dec.plant_seconds
                if dec.accepted:
                    incumbent, published = final, "correction"
                times = learned.times + len(x) * prob.dt
                params = learned.params.copy()
                params[-1] = incumbent.parameters
                n_steps, n_impr = n_steps + learned.n_steps, learned.n_improvements
                result_extra = {"qp": learned.qp, "qp_solve_ms": learned.qp_solve_ms,
                                "delta_mon": learned.delta_mon}
        except BaseException as exc:
            try:
                events.on_training_end(None)
            except BaseException as close_error:   # any: exc must not be replaced
                exc.add_note(f"a callback also failed at the end of the run: {close_error!r}")
            raise
        finally:
            if self.plant is None:
                plant.close()
        done = RedesignResult(
            algorithm=self.algorithm, times=times, params=params, grid=self.grid,
            actions=np.asarray(prob.actions), input_low=prob.input_low,
            input_high=prob.input_high, seed=seed_value, wall_time_s=time.perf_counter() - t0,
            n_steps=n_steps, n_improvements=n_impr, config=self.config,
            prototype=self._policy(gain), seed_gain=seed_gain, gain=gain, model=model,
            decisions=decisions, published=published, identification_seconds=len(x) * prob.dt,
            guard_plant_seconds=guard_s, notes=notes, **result_extra)
        events.on_training_end(done)
        return done

    def _guard(self, plant: Plant, incumbent: LQRPlusRBFPolicy, candidate: LQRPlusRBFPolicy,
               incumbent_returns: np.ndarray | None) -> GuardDecision:
        rd = self.redesign
        return guard(self.problem, plant, incumbent, candidate, confidence=rd.confidence,
                     margin=rd.margin, tol=rd.eval_tol, incumbent_returns=incumbent_returns)

    def _correct(self, ce_problem: Problem, plant: Plant, duration: float,
                 rng: np.random.Generator, events: BaseCallback) -> LearningResult:
        """The monotone RBF correction run on the certainty-equivalent problem."""
        from lqrl.learning.algorithms import MonotoneOnlineLSPI

        learner = MonotoneOnlineLSPI(ce_problem, self.config, plant=plant)
        return learner.learn(duration, seed=rng, callback=events)


class _Offset(BaseCallback):
    """The correction run's snapshots and improvements, told to the whole run's
    callback at the whole run's steps (its start and end are the whole run's)."""

    def __init__(self, events: BaseCallback, offset: int) -> None:
        super().__init__()
        self._events, self._offset = events, offset

    def on_snapshot(self, step: int, policy: Any) -> bool | None:
        return self._events.on_snapshot(self._offset + step, policy)

    def on_improvement(self, step: int, info: ImprovementInfo) -> None:
        self._events.on_improvement(self._offset + step, info)
