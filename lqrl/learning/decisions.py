"""How often and among which actions a learner decides: held actions and action levels.

**Held actions.** A learner may decide every ``hold`` samples instead of every one.

With a short sampling period one sample changes the state little, so the
Q-values of the discrete actions at a state differ by little (the *action
gap* is proportional to the sampling period), while the error of an RBF
approximation of ``Q`` does not shrink with it: the greedy policy of the
approximation then picks actions by its error. Holding each action for
``hold`` samples multiplies the gap by about ``hold``; the learner sees the
plant sampled every ``hold · dt`` seconds:

* :class:`HeldInputPlant` wraps a plant: one of its steps applies the input
  for ``hold`` steps of the plant and returns the state at the end;
* :func:`held_problem` is the problem the learner solves on it: the model
  ``x' = A^k x + (Σ_{i<k} A^i) B u`` (the exact zero-order hold of the
  discrete model over ``k = hold`` samples), the discount ``γ^k``, and the
  reward of a held action ``c · ρ(x, u)`` with ``c = Σ_{i<k} γ^i`` (the
  discounted sum of the ``k`` rewards with the state taken at its start: a
  first-order approximation whose error is ``O(k · dt)`` of the state's
  motion). Boxes, actions, periodic states and score states are the
  problem's.

The learned policy is a function of the state only; it is scored, exported
and deployed on the original problem at the original sampling period (it
may then switch at any sample, which a Q-function learned for held actions
ranks well). See :class:`~lqrl.learning.config.LSPIConfig` ``hold``.

**Action levels.** :func:`with_action_levels` replaces the problem's discrete
actions by ``levels`` equidistant values per input between that input's
smallest and largest action (their Cartesian product for several inputs):
``{-3, 0, 3}`` with 5 levels is ``{-3, -1.5, 0, 1.5, 3}``. See
``action_levels``.

:func:`learner_problem` applies both to the problem a learner is given.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import control
import numpy as np

from lqrl._validation import check_int
from lqrl.plants.base import Plant
from lqrl.problems.problem import Problem, grid_states

if TYPE_CHECKING:  # pragma: no cover
    from lqrl.learning.config import LSPIConfig

__all__ = ["HeldInputPlant", "held_problem", "learner_problem", "with_action_levels"]


class HeldInputPlant:
    """A plant whose one step applies the input for ``hold`` steps of ``plant``.

    Parameters
    ----------
    plant : Plant
        The plant sampled every ``plant.dt``.
    hold : int
        Steps of ``plant`` per step of this plant (>= 1).
    """

    def __init__(self, plant: Plant, hold: int) -> None:
        self.plant = plant
        self.hold = check_int("hold", hold, 1)

    @property
    def dt(self) -> float:
        """``hold · plant.dt`` (s)."""
        return self.hold * float(self.plant.dt)

    @property
    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The wrapped plant's state box."""
        return self.plant.state_bounds

    @property
    def input_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The wrapped plant's input box."""
        return self.plant.input_bounds

    def reset(self, x0: np.ndarray) -> np.ndarray:
        """Reset the wrapped plant to ``x0``."""
        return self.plant.reset(x0)

    def step(self, u: np.ndarray) -> np.ndarray:
        """Apply ``u`` for ``hold`` steps of the wrapped plant; the state at the end."""
        x = self.plant.step(u)
        for _ in range(self.hold - 1):
            x = self.plant.step(u)
        return x

    def close(self) -> None:
        """Close the wrapped plant."""
        self.plant.close()

    def __enter__(self) -> HeldInputPlant:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def held_problem(problem: Problem, hold: int) -> Problem:
    """The problem a learner that holds each action for ``hold`` samples solves.

    Parameters
    ----------
    problem : Problem
    hold : int
        Samples per decision (1 returns ``problem`` itself).

    Returns
    -------
    Problem
        Sampling period ``hold · dt``, model ``(A^k, Σ_{i<k} A^i B)``, discount
        ``γ^k``, reward weights ``c Q`` and ``c R`` with ``c = Σ_{i<k} γ^i``, the same
        boxes, actions, periodic states and score states, and as plant the
        problem's plant wrapped in a :class:`HeldInputPlant`.
    """
    k = check_int("hold", hold, 1)
    if k == 1:
        return problem
    A, B = problem.A, problem.B
    n = problem.nstates
    powers = [np.eye(n)]
    for _ in range(k - 1):
        powers.append(A @ powers[-1])
    A_k = A @ powers[-1]
    B_k = sum(p @ B for p in powers)
    system = control.ss(A_k, B_k, np.eye(n), np.zeros((n, problem.ninputs)), dt=k * problem.dt)
    weight = float(sum(problem.gamma**i for i in range(k)))
    return Problem(system, Q=weight * problem.Q, R=weight * problem.R, gamma=problem.gamma**k,
                   state_low=problem.state_low, state_high=problem.state_high,
                   input_low=problem.input_low, input_high=problem.input_high,
                   actions=problem.actions, eval_states=problem.eval_states,
                   name=problem.name, periodic=problem.periodic,
                   plant_factory=lambda: HeldInputPlant(problem.plant(), k))


def with_action_levels(problem: Problem, levels: int | None) -> Problem:
    """``problem`` with ``levels`` equidistant action levels per input (None: unchanged).

    Parameters
    ----------
    problem : Problem
    levels : int or None
        Levels per input (>= 2), from that input's smallest to its largest action.

    Returns
    -------
    Problem
        The same problem with the actions ``grid_states(levels per input)``.
    """
    if levels is None:
        return problem
    n = check_int("action_levels", levels, 2)
    acts = problem.actions
    axes = [np.linspace(acts[:, j].min(), acts[:, j].max(), n) for j in range(acts.shape[1])]
    return dataclasses.replace(problem, actions=grid_states(axes))


def learner_problem(problem: Problem, config: LSPIConfig) -> Problem:
    """The problem a learner with ``config`` solves: ``config.action_levels`` levels per
    input (:func:`with_action_levels`), each action held for ``config.hold`` samples
    (:func:`held_problem`)."""
    return held_problem(with_action_levels(problem, config.action_levels), config.hold)
