"""The guard of an LQR-seeded run: publish a new policy only when the plant says it is better.

The rule (:func:`guard`): the incumbent and the candidate are each rolled out
on the plant from the same test states ``x_1 ... x_M`` (by default the
problem's score states), over the score's horizon ``K``; the paired
differences of their discounted returns ``d_i = G_cand(x_i) - G_inc(x_i)``
give the one-sided lower confidence bound

``LCB = mean(d) - t_{confidence, M-1} · std(d) / √M``

and the candidate is published only if ``LCB > max(margin, 1e-9) · |mean G_inc|``
(the floor keeps a candidate equal to the incumbent to rounding out).
With the score states as test states and a deterministic plant, an accepted
candidate therefore scores at least as well as the incumbent on the plant
(the bound is below the exact mean difference); on a noisy plant the bound
holds with the stated confidence. The cost is ``M · K`` steps of plant time
per policy rolled out (the incumbent's returns are kept for the next test),
reported in :attr:`GuardDecision.plant_seconds`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from lqrl._validation import check_positive, fail
from lqrl.evaluation.scoring import (
    discounted_returns,
    horizon,
    plant_linear_dynamics,
    plant_returns,
)
from lqrl.plants.capabilities import LinearDynamics, SupportsBatchSteps
from lqrl.problems.problem import Problem

__all__ = ["ROUNDING", "GuardDecision", "guard", "policy_returns"]

#: The least relative improvement the bound must show whatever the margin: a candidate
#: that equals the incumbent to rounding is not published.
ROUNDING: float = 1e-9


@dataclass(frozen=True)
class GuardDecision:
    """The outcome of one :func:`guard` test.

    Attributes
    ----------
    accepted : bool
        Whether the candidate is published.
    incumbent_mean, candidate_mean : float
        Mean discounted returns over the test states.
    mean_difference : float
        ``candidate_mean - incumbent_mean``.
    lower_bound : float
        One-sided lower confidence bound of the mean difference.
    threshold : float
        What ``lower_bound`` had to exceed (``max(margin, ROUNDING) · |incumbent_mean|``).
    plant_seconds : float
        Plant time spent by this test's rollouts (the candidate's, plus the
        incumbent's when they were not given).
    incumbent_returns, candidate_returns : ndarray, shape (M,)
        The returns per test state (the next test's incumbent's, given back to it).
    """

    accepted: bool
    incumbent_mean: float
    candidate_mean: float
    mean_difference: float
    lower_bound: float
    threshold: float
    plant_seconds: float
    incumbent_returns: np.ndarray
    candidate_returns: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON summary (without the per-state returns)."""
        return {k: (bool(v) if k == "accepted" else float(v))
                for k, v in self.__dict__.items() if not k.endswith("_returns")}


def policy_returns(problem: Problem, policy: Callable[[np.ndarray], np.ndarray], plant: Any,
                   states: np.ndarray, tol: float = 0.1) -> tuple[np.ndarray, float]:
    """Discounted returns of ``policy`` from each of ``states`` on ``plant``, and the plant
    seconds they took (``len(states) · K · dt``).

    All states in one batch when the plant declares its linear dynamics
    (:class:`~lqrl.plants.capabilities.SupportsCompiledSteps`) or batch-steps
    (:class:`~lqrl.plants.capabilities.SupportsBatchSteps`), else one rollout
    after the other (each a ``reset``); the same returns either way.
    """
    steps = horizon(problem, tol)

    def act(x: np.ndarray) -> np.ndarray:
        u = np.asarray(policy(x), dtype=float).reshape(x.shape[0], problem.ninputs)
        return problem.saturate_input(u)

    linear = plant_linear_dynamics(problem, plant)
    if linear is not None:
        returns = discounted_returns(problem, states, act, steps, _Batched(linear))
    elif isinstance(plant, SupportsBatchSteps):
        returns = discounted_returns(problem, states, act, steps, plant)
    else:
        returns = plant_returns(problem, plant, states, act, steps)
    return np.asarray(returns, dtype=float), len(states) * steps * problem.dt


class _Batched:
    """Batch steps of declared linear dynamics ``clip(A x + B u)``."""

    def __init__(self, dynamics: LinearDynamics) -> None:
        self.dynamics = dynamics

    def batch_step(self, x: np.ndarray, u: np.ndarray, t: float = 0.0) -> np.ndarray:
        A, B, low, high = self.dynamics
        return np.clip(x @ A.T + u @ B.T, low, high)


def guard(problem: Problem, plant: Any, incumbent: Callable[[np.ndarray], np.ndarray],
          candidate: Callable[[np.ndarray], np.ndarray], *, states: Any = None,
          confidence: float = 0.95, margin: float = 0.0, tol: float = 0.1,
          incumbent_returns: np.ndarray | None = None) -> GuardDecision:
    """Test whether ``candidate`` is better than ``incumbent`` on ``plant`` (the module's rule).

    Parameters
    ----------
    problem : Problem
        The reward, discount, input box and (by default) the test states.
    plant : Plant
        Where the rollouts run (left open).
    incumbent, candidate : callable
        Policies mapping states (M, n) to inputs (M, m).
    states : array_like, shape (M, n), optional
        Test states; default ``problem.eval_states``. At least 2.
    confidence : float
        Level of the one-sided bound, in [0.5, 1).
    margin : float
        Relative improvement (>= 0) the bound must exceed.
    tol : float
        Truncation tolerance of the returns (the score's horizon).
    incumbent_returns : ndarray, shape (M,), optional
        The incumbent's returns from an earlier test on the same states (no
        plant time spent on them again).

    Returns
    -------
    GuardDecision
    """
    test = problem.eval_states if states is None else problem.check_states("states", states)
    if len(test) < 2:
        raise fail("states", "at least 2 test states (one per row)", test)
    if not (isinstance(confidence, (int, float)) and 0.5 <= confidence < 1):
        raise fail("confidence", "a probability in [0.5, 1)", confidence)
    margin = check_positive("margin", margin, allow_zero=True)
    seconds = 0.0
    if incumbent_returns is None:
        inc, seconds = policy_returns(problem, incumbent, plant, test, tol)
    else:
        inc = np.asarray(incumbent_returns, dtype=float)
        if inc.shape != (len(test),):
            raise fail("incumbent_returns", f"{len(test)} returns (one per test state)",
                       f"shape {inc.shape}")
    cand, spent = policy_returns(problem, candidate, plant, test, tol)
    d = cand - inc
    half = stats.t.ppf(confidence, len(d) - 1) * d.std(ddof=1) / math.sqrt(len(d))
    lcb = float(d.mean() - half)
    threshold = max(margin, ROUNDING) * abs(float(inc.mean()))
    return GuardDecision(accepted=bool(np.isfinite(lcb) and lcb > threshold),
                         incumbent_mean=float(inc.mean()), candidate_mean=float(cand.mean()),
                         mean_difference=float(d.mean()), lower_bound=lcb, threshold=threshold,
                         plant_seconds=seconds + spent, incumbent_returns=inc,
                         candidate_returns=cand)
