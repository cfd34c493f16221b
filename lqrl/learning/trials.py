"""What every executor of the learning loop shares: the per-trial random draws,
the check of a block's plant states, and the published policy.

The synchronous loop (:mod:`lqrl.learning.loop`) and the asynchronous and paced
executor (:mod:`lqrl.learning.asynchronous`) both draw a trial's randomness with
:func:`trial_draws`, so a seed means the same initial states and exploration
in every mode.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import numpy as np

from lqrl.errors import PlantError
from lqrl.plants.base import Plant
from lqrl.policies.base import Policy
from lqrl.problems.problem import Problem

if TYPE_CHECKING:  # pragma: no cover
    from lqrl.learning.lstdq import LSTDQ
    from lqrl.learning.stepping import Segment

__all__ = ["Learner", "Published", "check_finite_transitions", "trial_draws"]


class Published(NamedTuple):
    """The current policy of a run and the index of the last transition it was
    learned from (-1 for the initial policy)."""

    policy: Policy
    last_step: int


def trial_draws(rng: np.random.Generator, plant: Plant, problem: Problem, start: int,
                trial: int, eps0: float, decay: float) -> tuple[np.ndarray, np.ndarray,
                                                                 np.ndarray]:
    """Start the trial beginning at step ``start``: reset the plant and draw its randomness.

    The draws, in this order, are the convention that makes a seed reproduce a
    run: the initial state ``rng.uniform(low, high)``, ``trial`` uniform numbers
    for the ε-tests (``ε_k = ε_0 ρ^k``), ``trial`` exploratory action indices.

    Returns
    -------
    x0 : ndarray
    random_actions : ndarray of int64
    explore : ndarray of bool
    """
    x = plant.reset(rng.uniform(problem.state_low, problem.state_high))
    coins = rng.random(trial)
    random_actions = rng.integers(problem.n_actions, size=trial)
    explore = coins < eps0 * decay ** np.arange(start, start + trial)
    return x, random_actions, explore


def check_finite_transitions(next_states: np.ndarray | list[np.ndarray],
                             last_step: int) -> None:
    """Raise a :class:`~lqrl.errors.PlantError` for the first non-finite next state.

    ``next_states`` (an array, or a list of rows) are the states returned by
    the plant at the steps ``last_step - len + 1 ... last_step``. Checked once
    per block, not per step.
    """
    if len(next_states) == 0:
        return
    arr = np.asarray(next_states, dtype=float)
    finite = np.isfinite(arr).all(axis=1)
    if not finite.all():
        i = int(np.argmin(finite))
        k = last_step - len(next_states) + 1 + i
        raise PlantError(f"plant returned the non-finite state {arr[i].tolist()} at step {k}; "
                         "the run stops and keeps its data so far in the error's "
                         "partial_result")


class Learner(Protocol):
    """What an executor of the loop uses of a learner
    (:class:`lqrl.learning.loop.OnlineLearner`)."""

    problem: Problem
    config: Any

    @property
    def current(self) -> Published: ...

    @property
    def policy(self) -> Policy: ...

    def start(self, rng: np.random.Generator) -> LSTDQ: ...

    def accumulate(self, acc: LSTDQ, block: Segment, policy: Policy,
                   last_step: int) -> None: ...

    def improve(self, theta: np.ndarray, policy: Policy) -> np.ndarray: ...

    def publish(self, params: np.ndarray, last_step: int = -1) -> None: ...

    def improvement_qp_ms(self) -> float | None: ...

    def stepper(self, plant: Plant) -> Any: ...

    def capture(self, rng: np.random.Generator, acc: LSTDQ, pending: Segment, start: int,
                record: Any) -> Any: ...

    def restore(self, state: Any, rng: np.random.Generator, record: Any) -> LSTDQ: ...

    def restore_pending(self, state: Any, steps: Any) -> list[Segment]: ...
