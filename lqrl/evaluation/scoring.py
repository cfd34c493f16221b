"""Scores of policies: the average discounted return over a grid of initial states.

The return of each initial state is truncated after ``K`` steps, where ``K`` is
the smallest integer with ``γ^K · max|ρ| / (1 - γ) <= tol``: the rewards left
out can change the return by at most ``tol`` (the paper's 0.1). Simulations use
the problem's model (with the same state saturation as the plants), with
learning and exploration off.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np

from lqrl._validation import as_matrix, check_int, check_positive, fail
from lqrl.errors import InvalidParameterError
from lqrl.plants.base import Plant
from lqrl.plants.capabilities import (
    LinearDynamics,
    SupportsBatchSteps,
    SupportsCompiledFMUSteps,
    SupportsCompiledSteps,
)
from lqrl.problems.problem import Problem, grid_states
from lqrl.problems.returns import discounted_returns, horizon

if TYPE_CHECKING:  # pragma: no cover
    from lqrl.learning.results import LearningResult

__all__ = ["discounted_returns", "horizon", "learning_curve", "lqr_score",
           "plant_linear_dynamics", "plant_returns", "rollout", "score", "state_returns"]


def _initial_states(problem: Problem, x0: np.ndarray | None) -> np.ndarray:
    """``x0`` validated (shape, finite, inside the state box), or the problem's grid."""
    return problem.eval_states if x0 is None else problem.check_states("x0", x0)


def lqr_score(problem: Problem, tol: float = 0.1, plant: Plant | None = None) -> float:
    """:func:`score` of the saturated discounted LQR of ``problem`` (the reference line
    of a learning curve), on the model or on ``plant``."""
    from lqrl.control.lqr import discounted_lqr

    design = discounted_lqr(problem)
    return score(problem, lambda x: design.policy(x, problem), tol=tol, plant=plant)


def score(problem: Problem, policy: Callable[[np.ndarray], np.ndarray],
          x0: np.ndarray | None = None, tol: float = 0.1, plant: Plant | None = None) -> float:
    """Mean discounted return of ``policy`` over the initial states ``x0``.

    Parameters
    ----------
    problem : Problem
    policy : callable
        Maps states of shape (M, n) to inputs of shape (M, m); every lqrl policy
        does, and so does e.g. ``lambda x: np.clip(x @ L.T, -10, 10)``. Inputs are
        saturated to the problem's input bounds before being applied.
    x0 : array_like, shape (M, n), optional
        Initial states; default ``problem.eval_states`` (the paper's X0 for the
        DC motor).
    tol : float
        Truncation tolerance of the return (0.1).
    plant : Plant, optional
        Simulate this plant (an FMU, a nonlinear or a user plant) instead of
        the problem's own dynamics: all initial states in one batch if it
        supports :class:`~lqrl.plants.capabilities.SupportsBatchSteps`, else one
        after the other, each starting with ``plant.reset``. The plant is not
        closed. Without it, a
        problem whose plant is its linear model (``problem.plant_is_model``)
        is simulated in one batch, any other on a new instance of
        ``problem.plant()``.
    """
    return float(np.mean(state_returns(problem, policy, x0, tol, plant)))


def state_returns(problem: Problem, policy: Callable[[np.ndarray], np.ndarray],
                  x0: np.ndarray | None = None, tol: float = 0.1,
                  plant: Plant | None = None) -> np.ndarray:
    """Discounted return of ``policy`` from each initial state, simulated as by
    :func:`score` (whose value is their mean).

    Parameters
    ----------
    problem, policy, x0, tol, plant
        As for :func:`score`.

    Returns
    -------
    ndarray, shape (M,)
        One return per row of ``x0``; on a plant stepped one state at a time
        each depends on its own initial state only, so any slice of ``x0`` gives
        the same numbers for its rows.
    """
    states = _initial_states(problem, x0)
    m = problem.ninputs

    def act(x: np.ndarray) -> np.ndarray:
        u = np.asarray(policy(x), dtype=float)
        if u.size != x.shape[0] * m:
            raise InvalidParameterError(
                f"policy: expected {m} input(s) per state, i.e. shape ({x.shape[0]}, {m}), "
                f"got shape {u.shape}")
        if not np.all(np.isfinite(u)):
            raise fail("policy", "finite inputs", u[~np.isfinite(u)][:3])
        return problem.saturate_input(u.reshape(x.shape[0], m))

    steps = horizon(problem, tol)
    if plant is None and problem.plant_is_model:
        return discounted_returns(problem, states, act, steps)
    with _plant_for(problem, plant) as sim:
        if _batch_steps(sim):
            return discounted_returns(problem, states, act, steps, sim)
        return plant_returns(problem, sim, states, act, steps)


def learning_curve(problem: Problem, result: LearningResult, x0: np.ndarray | None = None,
                   tol: float = 0.1, plant: Plant | None = None,
                   progress: bool = False, workers: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Scores of every policy snapshot of a learning run.

    All snapshots are simulated together, as one batch of shape (snapshots,
    initial states), each acting as its policy does
    (:meth:`lqrl.policies.Policy.stacked_inputs`). On linear dynamics -- the
    problem's model (periodic states wrapped, as its plant does) or a plant
    declaring :class:`~lqrl.plants.capabilities.SupportsCompiledSteps` -- and
    for a policy with a compiled form, the batch runs in compiled code
    (:func:`lqrl.evaluation.batch.compiled_returns`), with the same results.
    On an FMU whose steps compile
    (:class:`~lqrl.plants.capabilities.SupportsCompiledFMUSteps`) and a policy
    that acts continuously, each trajectory runs in compiled code
    (:mod:`lqrl.evaluation.fmu_rollouts`; the Python path's returns to
    rounding). On a plant that batch-steps
    (:class:`~lqrl.plants.capabilities.SupportsBatchSteps`) the batch is
    numpy's; on any other plant each snapshot is scored by :func:`score`,
    where ``workers > 1`` and the plant can be built in other processes
    (:mod:`lqrl.evaluation.pool`: a plant with a picklable ``factory()``,
    such as :class:`~lqrl.plants.fmu.FMUPlant`, or the problem's own plant)
    on this process and ``workers - 1`` worker processes, each with its own
    plant instance; the scores are the serial path's.

    Parameters
    ----------
    problem : Problem
        The model, reward, γ and (by default) the score states.
    result : LearningResult
        The run whose snapshots are scored.
    x0 : ndarray, shape (M, nstates), optional
        Initial states instead of ``problem.eval_states``.
    tol : float
        Truncation tolerance of each return (0.1).
    plant : Plant, optional
        Score on this plant instead of the problem's model.
    progress : bool
        Show a progress bar (scoring on a plant one snapshot at a time).
    workers : int
        Processes that score the snapshots on a plant stepped in Python: this
        one, on ``plant``, and ``workers - 1`` started for the call (1: this
        process alone); the scores are the same for any number.

    Returns
    -------
    times, scores : ndarray, shape (S,)
    """
    workers = check_int("workers", workers, 1)
    states = _initial_states(problem, x0)
    params = result.params                          # (S, P, N)
    prototype = result.prototype
    x_init = np.broadcast_to(states, (params.shape[0], *states.shape))
    steps = horizon(problem, tol)

    def act(x: np.ndarray) -> np.ndarray:
        return problem.saturate_input(prototype.stacked_inputs(params, x))

    def compiled(dynamics: LinearDynamics | None, wrap: np.ndarray | None = None
                 ) -> np.ndarray | None:
        if dynamics is None or not _inside(states, dynamics):
            return None
        from lqrl.evaluation.batch import compiled_returns

        returns = compiled_returns(problem, prototype, params, result.actions, states,
                                   steps, dynamics, wrap)
        return None if returns is None else returns.mean(axis=1)

    if plant is None and problem.plant_factory is None:   # the model, periodic states wrapped
        fast = compiled(LinearDynamics(problem.A, problem.B, problem.state_low,
                                       problem.state_high), np.array(problem.periodic))
        if fast is not None:
            return result.times.copy(), fast
    if plant is None and problem.plant_is_model:
        returns = discounted_returns(problem, x_init, act, steps)
        return result.times.copy(), returns.mean(axis=1)
    with _plant_for(problem, plant) as sim:
        fast = compiled(plant_linear_dynamics(problem, sim))
        if fast is None:
            fast = _compiled_fmu(problem, result, states, steps, sim)
        if fast is not None:
            return result.times.copy(), fast
        if _batch_steps(sim):                         # every snapshot and state at once
            returns = discounted_returns(problem, x_init, act, steps, sim)
            return result.times.copy(), returns.mean(axis=1)
        from lqrl.evaluation.pool import plant_recipe, pooled_scores

        recipe = plant_recipe(problem, plant) if workers > 1 else None
        if recipe is not None:
            policies = [result.policy(i) for i in range(len(result.times))]
            return result.times.copy(), pooled_scores(problem, recipe, policies, states, tol,
                                                       workers, progress, plant=sim)
        scores = [score(problem, result.policy(i), states, tol, plant=sim)
                  for i in _progress(range(len(result.times)), progress,
                                     "scoring on the plant")]
    return result.times.copy(), np.asarray(scores)


def _compiled_fmu(problem: Problem, result: LearningResult, states: np.ndarray, steps: int,
                  plant: Plant) -> np.ndarray | None:
    """Mean returns of every snapshot on a plant whose FMU steps compile for every
    input in the problem's box (:mod:`lqrl.evaluation.fmu_rollouts`), else None."""
    if not isinstance(plant, SupportsCompiledFMUSteps):
        return None
    corners = grid_states(list(zip(problem.input_low, problem.input_high)))
    fmu = plant.compiled_fmu(np.vstack([problem.actions, corners]))
    if fmu is None or fmu.state_low.shape != (problem.nstates,) or not (
            np.all(states >= fmu.state_low) and np.all(states <= fmu.state_high)):
        return None
    from lqrl.evaluation.fmu_rollouts import fmu_returns

    returns = fmu_returns(problem, result.prototype, result.params, states, steps, fmu,
                          plant.compiled_failure)
    return None if returns is None else returns.mean(axis=1)


def _batch_steps(plant: Plant) -> bool:
    """True if the plant's batch step is its step (not a re-initialising model of it)."""
    return isinstance(plant, SupportsBatchSteps) and getattr(plant, "batch_step_is_step", True)


def plant_linear_dynamics(problem: Problem, plant: Plant) -> LinearDynamics | None:
    """The plant's :class:`LinearDynamics` for any input in the problem's input box (and
    its discrete actions), if it declares them; else None.

    Parameters
    ----------
    problem : Problem
        Gives the input box, the discrete actions and the expected shapes.
    plant : Plant
        Any plant; only one declaring ``SupportsCompiledSteps`` can answer.
    """
    if not isinstance(plant, SupportsCompiledSteps):
        return None
    corners = grid_states(list(zip(problem.input_low, problem.input_high)))
    dynamics = plant.compiled_dynamics(np.vstack([problem.actions, corners]))
    n, m = problem.nstates, problem.ninputs
    if dynamics is None or np.shape(dynamics.A) != (n, n) or np.shape(dynamics.B) != (n, m):
        return None
    return dynamics


def _inside(states: np.ndarray, dynamics: LinearDynamics) -> bool:
    """True if every initial state lies in the dynamics' state box (a plant's ``reset``
    rejects the others, which the general path then reports)."""
    return bool(np.all(states >= dynamics.state_low) and np.all(states <= dynamics.state_high))


@contextmanager
def _plant_for(problem: Problem, plant: Plant | None) -> Iterator[Plant]:
    """``plant`` (left open), or a new instance of the problem's own plant (closed after)."""
    if plant is not None:
        if abs(plant.dt - problem.dt) > 1e-12 * problem.dt:
            raise fail("plant", f"a plant with dt = {problem.dt} (the problem's)",
                       f"dt={plant.dt}")
        yield plant
        return
    own = problem.plant()
    try:
        yield own
    finally:
        own.close()


def _progress(items: range, show: bool, what: str) -> Any:
    if not show:
        return items
    from tqdm import tqdm

    return tqdm(items, desc=what, unit="policy", leave=False)


def plant_returns(problem: Problem, plant: Plant, x0: np.ndarray,
                  act: Callable[[np.ndarray], np.ndarray], steps: int) -> np.ndarray:
    """Discounted returns of the initial states ``x0`` (M, n) simulated on ``plant``.

    Each state is a ``reset`` followed by ``steps`` steps with the (already
    saturated) inputs ``act(x)`` of shape (1, m); the reward is the problem's,
    on the state the plant returns.
    """
    out = np.empty(len(x0))
    g = problem.gamma
    for i, start in enumerate(x0):
        x = np.asarray(plant.reset(start), dtype=float)
        total, disc = 0.0, 1.0
        for _ in range(steps):
            u = act(x[None, :])
            total += disc * float(np.asarray(problem.reward(x[None, :], u)).reshape(-1)[0])
            x = np.asarray(plant.step(u[0]), dtype=float)
            disc *= g
        out[i] = total
    return out


def rollout(problem: Problem, policy: Callable[[np.ndarray], np.ndarray], x0: np.ndarray,
            duration: float, plant: Plant | None = None) -> dict[str, np.ndarray]:
    """Controlled trajectory from one initial state.

    Simulated like :func:`score`: on the problem's linear model, on ``plant`` if
    given, else on a new instance of the problem's own plant where that is not
    its model.

    Parameters
    ----------
    problem : Problem
        The model, reward and boxes.
    policy : callable
        ``policy(x)`` for states of shape (M, n), returning inputs (M, m).
    x0 : array_like, shape (nstates,)
        The initial state.
    duration : float
        Simulated time (s).
    plant : Plant, optional
        Simulate on this plant.

    Returns
    -------
    dict
        ``t`` (K+1,), ``x`` (K+1, n), ``u`` (K, m) and ``r`` (K,).
    """
    x = as_matrix("x0", np.ravel(x0), (problem.nstates,))
    steps = int(round(check_positive("duration", duration) / problem.dt))
    xs, us, rs = [x], [], []
    with ExitStack() as stack:
        sim = None
        if plant is not None or not problem.plant_is_model:
            sim = stack.enter_context(_plant_for(problem, plant))
            x = np.asarray(sim.reset(x), dtype=float)
            xs = [x]
        for _ in range(steps):
            u = problem.saturate_input(np.reshape(policy(x[None, :]), (problem.ninputs,)))
            rs.append(problem.reward(x, u))
            if sim is None:
                x = problem.saturate_state(problem.A @ x + problem.B @ u)
            else:
                x = np.asarray(sim.step(u), dtype=float)
            xs.append(x)
            us.append(u)
    return {"t": np.arange(steps + 1) * problem.dt, "x": np.array(xs), "u": np.array(us),
            "r": np.array(rs)}
