"""Learner settings derived from a problem: :func:`config_for_problem`.

The paper's settings (Sec. IV-B, :class:`~lqrl.learning.config.LSPIConfig`'s
defaults) were tuned for the DC motor: a 9 × 9 grid, 1.5-s trials, ε from 1
to 0.1 over the first 200 s of a 600-s run, N_s = 1000 improvement samples.
For another plant each setting is scaled from the DC motor by the quantity
it depends on, so that the DC motor gets exactly the paper's settings:

* **trial length** ∝ the closed-loop settling time of the discounted LQR
  (2 % of the slowest closed-loop pole): a trial must last long enough for a
  good policy to bring the state near the equilibrium, which is where the
  score is earned. ``1.5 s · t_s / t_s(DC motor)``, rounded up to 0.5 s and
  clipped to ``[0.5 s, duration / 400]``: a run has at least the paper's 400
  trials (600 s / 1.5 s). Once the policy stabilises the plant, the samples
  of a trial gather at the equilibrium after a settling time, so the trials'
  initial states are what spreads the data over the box; a box of more
  dimensions needs at least as many of them as the DC motor's. On the
  cart-pole (settling time 7.2 s, its slow mode the cart's return) this cuts
  the trials from 12 s to 1.5 s and halves the end-of-run loss of the
  LQR-seeded learner (``docs/studies.md``).
* **exploration**: ε decays from 1 to 0.1 over ``duration / 3``, as in the
  paper, stretched by ``sqrt(n / 243)`` (``n`` Q-function basis functions,
  243 on the DC motor; more basis functions need more exploratory samples
  before ``Γ`` is well determined) up to ``2 · duration / 3``, so that the
  last third of a run always mostly exploits.
* **grid sizes**: the problem's recommended ``rbf_sizes`` (9 × 9 for the DC
  motor; every registry problem has them), or 9 per state, reduced one RBF per
  state at a time until the run's memory estimate
  (:func:`~lqrl.learning.run_size.estimate_run_size`) is within
  ``memory_budget`` and the LSTD-Q solves (:func:`solve_flops` each, one per
  improvement: ``2n³/3`` for an LU factorization, above
  :data:`~lqrl.learning.lstdq.ITERATIVE_SIZE` ``4 n² K_θ`` for the update of
  ``Γ⁻¹``) within ``time_budget`` at ``flops`` per second.
* **improvement samples**: ``max(1000, 2 N)`` for ``N`` state RBFs (eq. 12
  needs at least ``N``; twice as many keeps the fit well posed).
* **policy** (Algorithm 2): ``"lqr+rbf"``, the discounted LQR gain plus a
  learned monotone RBF correction, when the plant is the problem's own linear
  model (:attr:`~lqrl.problems.problem.Problem.plant_is_model`) and that model
  is open-loop unstable (spectral radius of ``A`` above 1); otherwise the
  paper's ``"rbf"``. Two reasons. From ``ϑ = 0`` an unstable plant leaves the
  state box within a few of its time constants, so nearly all the samples of
  a trial lie on the box's boundary. And the improvement operator of
  Algorithm 2 (greedy targets among the discrete actions, fitted by a
  monotone RBF policy) cannot hold a near-optimal policy of such a plant even
  with exact Q-functions: on the cart-pole's 5⁴ RBFs, policy iteration with
  it cycles between about 7 % and 20 % worse than the saturated LQR from the
  zero and the LQR-fitted start alike, while with the LQR part it stays
  within 0.1 % (``docs/studies.md``). On a linear model the LQR is the
  optimal controller without the input and state limits, so only a
  correction is left to learn; a plant that is not the model (a nonlinear
  plant, periodic states) keeps the RBF policy, since the linearisation's
  gain may be a poor prior away from its equilibrium. Online LSPI
  (``algorithm="online"``) has no explicit policy and always gets ``"rbf"``.
* **decisions** (``hold``, ``action_levels``): where the plant is not the
  problem's own linear model and ``γ > 0.95`` (the paper's), a decision every
  ``⌈ln 0.95 / ln γ⌉`` samples, so that the discount per decision is at most
  the paper's, among ``2 L - 1`` levels per input (``L`` the most levels of
  any input among the problem's actions: their midpoints added); otherwise a
  decision every sample among the problem's actions. The Q-values of two
  actions at a state differ by what one decision changes, about
  ``1 - γ^hold`` of their scale, while the error of the RBF fit does not
  shrink with the sampling period; on a nonlinear plant, whose ``Q`` is far
  from the LQR's quadratic, the greedy policy then follows the fit error.
  Holding each action widens the gap (:mod:`lqrl.learning.decisions`), and
  the midpoints give a held input the intermediate values a continuous input
  takes. On the pendulum swing-up (γ = 0.98): 3 samples, 5 levels; offline
  LSPI on 60,000 uniform transitions reaches −1489 on the 28-state grid
  deciding every sample, −1468 every 3 samples, −1452 with 5 levels too
  (``docs/studies.md``).
* **regional prior** (Algorithm 2, ``region``, ``region_margin``): along a
  periodic state whose monotonicity direction (the discounted LQR's) is
  non-zero, monotone only within ``±period/8`` of the equilibrium (the
  origin; ``±π/4`` for an angle, where ``sin α`` is within 10 % of ``α``),
  the other states free, widened by one grid step (none where one step would
  reach the wrap): a policy cannot be monotone round a circle, and the
  learner refuses monotonicity along a periodic state whose constrained
  centres span the wrap (:func:`lqrl.policies.check_periodic_monotonicity`).

:func:`score_state_grid` gives a score grid of tractable size for problems
without one.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from lqrl._validation import check_positive, fail
from lqrl.learning.config import LSPIConfig
from lqrl.learning.lstdq import ITERATIVE_SIZE
from lqrl.learning.run_size import estimate_run_size
from lqrl.problems.problem import Problem, grid_states

__all__ = ["config_for_problem", "default_decisions", "default_policy", "default_region",
           "score_state_grid", "settling_time", "solve_flops"]

#: The paper's settings, from which the others are scaled.
_PAPER = LSPIConfig()
_PAPER_DURATION = 600.0
_PAPER_TRIALS = 400       # 600 s of 1.5-s trials
_PAPER_BASIS = 243          # 3 actions × 9 × 9 RBFs on the DC motor
_MAX_PER_STATE = 9
_MIN_PER_STATE = 3
#: Half-width of the derived monotone region along a periodic state, as a fraction of
#: its period: π/4 for an angle, where sin α is within 10 % of α.
_PERIODIC_REGION = 1.0 / 8.0
#: Grid steps by which a derived region is widened (region_margin).
_REGION_MARGIN = 1.0
#: The paper's discount per decision (the DC motor's γ): a learner on a plant that is
#: not its model decides at most as often as keeps its discount per decision at this.
_PAPER_GAMMA = 0.95


def solve_flops(n: int, k_theta: int) -> float:
    """Floating-point operations of one LSTD-Q solve with ``n`` unknowns.

    ``2n³/3`` (an LU factorization) up to
    :data:`~lqrl.learning.lstdq.ITERATIVE_SIZE`, above it ``4 n² K_θ``: the
    Woodbury update of ``Γ⁻¹`` by ``K_θ`` transitions (its products with the
    block-sparse ``U`` and ``Vᵀ`` and the rank-``K_θ`` update, ``≈ 3.3 n² K_θ``
    for three actions) and the accumulation of ``Γ``.

    Parameters
    ----------
    n : int
        Q-function basis functions.
    k_theta : int
        Transitions between two solves.

    Returns
    -------
    float
    """
    if n <= ITERATIVE_SIZE:
        return 2.0 * n**3 / 3.0
    return 4.0 * n**2 * k_theta


def settling_time(problem: Problem, tol: float = 0.02) -> float:
    """Time (s) for the slowest closed-loop mode of the discounted LQR to decay to ``tol``.

    Parameters
    ----------
    problem : Problem
    tol : float
        Remaining fraction (2 %).

    Returns
    -------
    float
        ``dt · ln(tol) / ln(max |λ_cl|)``; ``dt`` if the closed loop is deadbeat.
    """
    from lqrl.control.lqr import discounted_lqr

    tol = check_positive("tol", tol)
    radius = float(np.max(np.abs(discounted_lqr(problem).closed_loop_eigenvalues)))
    if radius <= 0.0:
        return problem.dt
    if radius >= 1.0:
        raise fail("problem", "a problem whose discounted LQR closed loop is stable",
                   f"spectral radius {radius:.6g}")
    return problem.dt * math.log(tol) / math.log(radius)


def default_policy(problem: Problem, algorithm: str = "monotone") -> str:
    """The policy kind :func:`config_for_problem` chooses (rule: module docstring).

    Parameters
    ----------
    problem : Problem
    algorithm : {"monotone", "online"}
        Algorithm 2 or Algorithm 1 (which has no explicit policy: always ``"rbf"``).

    Returns
    -------
    str
        ``"lqr+rbf"`` for Algorithm 2 on a problem whose plant is its own linear
        model and whose model is open-loop unstable, else ``"rbf"``.
    """
    if algorithm not in ("monotone", "online"):
        raise fail("algorithm", "'monotone' or 'online'", algorithm)
    if algorithm == "online" or not problem.plant_is_model:
        return "rbf"
    radius = float(np.max(np.abs(np.linalg.eigvals(problem.A))))
    # an integrator (the DC motor's angle) is not unstable: a margin for rounding
    return "lqr+rbf" if radius > 1.0 + 1e-9 else "rbf"


def default_decisions(problem: Problem) -> tuple[int, int | None]:
    """``(hold, action_levels)`` that :func:`config_for_problem` derives (rule: module
    docstring).

    Parameters
    ----------
    problem : Problem

    Returns
    -------
    (int, int or None)
        ``(1, None)`` (a decision every sample among the problem's actions) when the
        plant is the problem's own linear model or ``γ <= 0.95``; otherwise ``hold =
        ⌈ln 0.95 / ln γ⌉`` and ``2 L - 1`` levels per input (``L`` the most levels
        any input has among the problem's actions: their midpoints added).
    """
    if problem.plant_is_model or problem.gamma <= _PAPER_GAMMA:
        return 1, None
    hold = math.ceil(round(math.log(_PAPER_GAMMA) / math.log(problem.gamma), 9))
    levels = max(np.unique(problem.actions[:, j]).size for j in range(problem.ninputs))
    return hold, 2 * levels - 1


def default_region(problem: Problem, sizes: tuple[int, ...],
                   delta_mon: np.ndarray | None = None
                   ) -> tuple[tuple[tuple[float, ...], tuple[float, ...]], float] | None:
    """The regional prior :func:`config_for_problem` derives for Algorithm 2 (rule:
    module docstring), as ``(region, region_margin)``; None where monotonicity may hold
    on the whole box.

    Parameters
    ----------
    problem : Problem
    sizes : tuple of int
        The RBF grid the region's margin is measured on.
    delta_mon : array_like, optional
        Monotonicity directions; default those of the problem's discounted LQR.

    Returns
    -------
    ((low, high), margin) or None
        None when no periodic state has a non-zero direction. Otherwise the box with
        every periodic state restricted to ``±period/8`` about the equilibrium (the
        origin) and the other states free, widened by one grid step, or by none
        where one step would reach the wrap.
    """
    from lqrl.control.lqr import discounted_lqr
    from lqrl.learning.basis import RBFGrid
    from lqrl.policies.constraints import check_delta, region_mask

    delta = check_delta(discounted_lqr(problem).delta_mon if delta_mon is None else delta_mon,
                        problem.nstates, "delta_mon")
    constrained = [bool(per and np.any(delta[:, d])) for d, per in enumerate(problem.periodic)]
    if not any(constrained):
        return None
    low = np.array(problem.state_low, dtype=float)
    high = np.array(problem.state_high, dtype=float)
    for d, on in enumerate(constrained):
        if on:
            half = _PERIODIC_REGION * (high[d] - low[d])
            low[d], high[d] = max(low[d], -half), min(high[d], half)
    grid = RBFGrid(problem.state_low, problem.state_high, sizes, periodic=problem.periodic)
    margin = _REGION_MARGIN
    mask = region_mask(grid, low, high, margin)
    for d, on in enumerate(constrained):
        along = mask.any(axis=tuple(k for k in range(grid.ndim) if k != d))
        if on and along[0] and along[-1]:
            margin = 0.0
    return (tuple(low.tolist()), tuple(high.tolist())), margin


def _paper_settling() -> float:
    from lqrl.problems.dc_motor import dc_motor_problem

    return settling_time(dc_motor_problem())


def config_for_problem(problem: Problem, *, duration: float = 600.0,
                       memory_budget: int = 2**30, time_budget: float = 600.0,
                       flops: float = 2e10, sizes: tuple[int, ...] | None = None,
                       algorithm: str = "monotone", **overrides: Any) -> LSPIConfig:
    """An :class:`~lqrl.learning.config.LSPIConfig` for ``problem`` (rules: module docstring).

    Parameters
    ----------
    problem : Problem
    duration : float
        Simulated length of the run (s) the settings are for.
    memory_budget : int
        Bytes the run's arrays may take (1 GiB).
    time_budget : float
        Seconds the LSTD-Q solves of the run may take at ``flops``.
    flops : float
        Floating-point operations per second of one core (2e10 is a
        conservative figure for LAPACK's LU on a current x86 core).
    sizes : tuple of int, optional
        Grid sizes to use instead of the derived ones.
    algorithm : {"monotone", "online"}
        The learner the settings are for: Algorithm 2
        (:class:`~lqrl.learning.algorithms.MonotoneOnlineLSPI`) or Algorithm 1
        (:class:`~lqrl.learning.algorithms.OnlineLSPI`); only ``policy`` depends on it.
    **overrides
        Any other field of :class:`~lqrl.learning.config.LSPIConfig`. The memory
        and time budgets count the run with them (``k_theta``, ``n_samples`` and
        ``snapshot_interval`` change its cost).

    Returns
    -------
    LSPIConfig
        For the DC motor with the defaults, exactly ``LSPIConfig()``.
    """
    if not isinstance(problem, Problem):
        raise fail("problem", "an lqrl.Problem", type(problem).__name__)
    duration = check_positive("duration", duration)
    if isinstance(memory_budget, bool) or not isinstance(memory_budget, (int, np.integer)) \
            or memory_budget <= 0:
        raise fail("memory_budget", "a positive number of bytes", memory_budget)
    time_budget = check_positive("time_budget", time_budget)
    policy = default_policy(problem, algorithm)
    flops = check_positive("flops", flops)
    # the run is budgeted as it will be made: with the overrides' settings
    shape = LSPIConfig(**{k: v for k, v in overrides.items()
                          if k in ("k_theta", "snapshot_interval", "n_samples")})
    k_theta = shape.k_theta
    hold, levels = default_decisions(problem)
    hold = overrides.get("hold", hold)
    levels = overrides.get("action_levels", levels)
    n_actions = problem.n_actions if levels is None else levels ** problem.ninputs
    n_improvements = duration / (problem.dt * hold * k_theta)

    def samples(n_rbf: int) -> int:
        return int(overrides.get("n_samples", max(_PAPER.n_samples, 2 * n_rbf)))

    def fits(s: tuple[int, ...]) -> bool:
        size = estimate_run_size(s, n_actions, problem.ninputs,
                                 samples(int(np.prod(s))),
                                 int(duration / shape.snapshot_interval) + 2, True)
        n = size.n_q_basis
        return (size.bytes <= memory_budget
                and n_improvements * solve_flops(n, k_theta) / flops <= time_budget)

    if sizes is None:
        grid = list(problem.rbf_sizes or (_MAX_PER_STATE,) * problem.nstates)
        while not fits(tuple(grid)):
            if max(grid) <= _MIN_PER_STATE:
                raise fail("memory_budget", f"a memory and time budget for at least "
                           f"{_MIN_PER_STATE} RBFs per state", memory_budget)
            i = int(np.argmax(grid))          # the largest first: a balanced grid
            grid[i] -= 1
        sizes = tuple(grid)
    n_rbf = int(np.prod(sizes))
    n_basis = n_actions * n_rbf

    ratio = settling_time(problem) / _paper_settling()
    trial = math.ceil(round(_PAPER.trial_length * ratio / 0.5, 9)) * 0.5
    trial = min(max(trial, 0.5), max(0.5, duration / _PAPER_TRIALS))
    stretch = min(2.0, max(1.0, math.sqrt(n_basis / _PAPER_BASIS)))
    eps_time = _PAPER.epsilon_final_time * (duration / _PAPER_DURATION) * stretch
    settings: dict[str, Any] = {
        "sizes": tuple(sizes),
        "trial_length": trial,
        "epsilon_final_time": eps_time,
        "n_samples": max(_PAPER.n_samples, 2 * n_rbf),
        "policy": policy,
        "hold": hold,
        "action_levels": levels,
    }
    if algorithm == "monotone" and "region" not in overrides:
        derived = default_region(problem, tuple(sizes))
        if derived is not None:
            settings["region"], settings["region_margin"] = derived
    settings.update(overrides)
    return LSPIConfig(**settings)


def score_state_grid(problem: Problem, max_states: int = 729) -> np.ndarray:
    """Score states of tractable size: the problem's own if small enough, else a grid.

    The grid has ``{-h/2, 0, h/2}`` on every axis (``h`` the box's half-width
    about its centre), i.e. ``3^D`` states, with axes reduced to their centre
    value from the last state on until at most ``max_states`` remain.

    Parameters
    ----------
    problem : Problem
    max_states : int
        Largest number of score states (729 = 3⁶).

    Returns
    -------
    ndarray, shape (M, nstates)
    """
    if isinstance(max_states, bool) or not isinstance(max_states, (int, np.integer)) \
            or max_states < 1:
        raise fail("max_states", "a positive integer", max_states)
    own = problem.eval_states
    if own is not None and len(own) <= max_states:
        return np.array(own)
    centre = (problem.state_low + problem.state_high) / 2
    half = (problem.state_high - problem.state_low) / 2
    axes = [[c - h / 2, c, c + h / 2] for c, h in zip(centre, half)]
    d = len(axes)
    while math.prod(len(a) for a in axes) > max_states and d > 0:
        d -= 1
        axes[d] = [axes[d][1]]
    return grid_states(axes)
