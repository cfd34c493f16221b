"""Scores: truncated discounted returns over X0, the horizon, learning curves, rollouts."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

import lqrl
from lqrl import horizon, learning_curve, rollout, score
from lqrl.control.lqr import LQRDesign
from lqrl.learning.loop import LearningResult

Policy = Callable[[np.ndarray], np.ndarray]


def independent_return(problem: lqrl.Problem, policy: Policy, x0: np.ndarray,
                       steps: int) -> float:
    """Discounted return of one initial state by a plain loop (not lqrl.evaluation.scoring).

    Next state ``clip(A x + B sat(u))``, reward ``−xᵀQx − uᵀRu`` of the current
    state and the applied (saturated) input.
    """
    A, B, Q, R = problem.A, problem.B, problem.Q, problem.R
    x = np.array(x0, dtype=float)
    total, disc = 0.0, 1.0
    for _ in range(steps):
        u = np.clip(np.reshape(policy(x[None, :]), -1), problem.input_low, problem.input_high)
        total += disc * float(-(x @ Q @ x) - (u @ R @ u))
        x = np.clip(A @ x + B @ u, problem.state_low, problem.state_high)
        disc *= problem.gamma
    return total


def independent_score(problem: lqrl.Problem, policy: Policy, steps: int) -> float:
    return float(np.mean([independent_return(problem, policy, x0, steps)
                          for x0 in problem.eval_states]))


@pytest.mark.parametrize("tol", [0.1, 1.0, 1e-3])
def test_horizon_is_the_smallest_sufficient(problem: lqrl.Problem, tol: float) -> None:
    K = horizon(problem, tol)
    g, bound = problem.gamma, problem.reward_bound()
    assert g**K * bound / (1 - g) <= tol
    assert g ** (K - 1) * bound / (1 - g) > tol


def test_horizon_for_other_gamma() -> None:
    p = lqrl.dc_motor_problem(gamma=0.5)
    K = horizon(p, 0.1)
    assert 0.5**K * p.reward_bound() / 0.5 <= 0.1 < 0.5 ** (K - 1) * p.reward_bound() / 0.5
    assert K < horizon(lqrl.dc_motor_problem(), 0.1)


def test_reference_scores(problem: lqrl.Problem, lqr_score: float, zero_score: float) -> None:
    # DESIGN.md's reference figures, to their printed precision.
    assert lqr_score == pytest.approx(-226.8, abs=0.05)
    assert zero_score == pytest.approx(-500.0, abs=0.5)


@pytest.mark.parametrize("which", ["lqr", "zero", "quantized-lqr"])
def test_score_equals_independent_rollout(problem: lqrl.Problem, design: LQRDesign,
                                          which: str) -> None:
    def quantized(x: np.ndarray) -> np.ndarray:
        u = design.policy(x, problem)
        return problem.actions[np.argmin(np.abs(u - problem.actions.T), axis=1)]

    policy = {"lqr": lambda x: design.policy(x, problem),
              "zero": lambda x: np.zeros((x.shape[0], 1)),
              "quantized-lqr": quantized}[which]
    K = horizon(problem, 0.1)
    s = score(problem, policy)
    # Same horizon: the same number, by a different loop.
    assert s == pytest.approx(independent_score(problem, policy, K), rel=1e-10)
    # Twice the horizon (the tail beyond is below γ^(2K)·max|ρ|/(1−γ) < 1e-3):
    # within the guaranteed truncation error of 0.1.
    long = independent_score(problem, policy, 2 * K)
    assert abs(s - long) <= 0.1
    if which == "quantized-lqr":
        assert s == pytest.approx(-229.5, abs=0.05)         # DESIGN.md


def test_unsaturated_output_is_saturated_by_score(problem: lqrl.Problem,
                                                  design: LQRDesign) -> None:
    raw = score(problem, lambda x: x @ design.L.T)
    assert raw == pytest.approx(score(problem, lambda x: design.policy(x, problem)), rel=1e-12)


def test_score_on_other_initial_states(problem: lqrl.Problem) -> None:
    x0 = np.array([[0.0, 0.0]])
    assert score(problem, lambda x: np.zeros((x.shape[0], 1)), x0=x0) == 0.0
    x0 = np.array([[1.0, 0.0]])
    assert score(problem, lambda x: np.zeros((x.shape[0], 1)), x0=x0) == pytest.approx(
        -5.0 / (1 - problem.gamma), abs=0.1)             # angle stays at 1 rad


@pytest.mark.parametrize("which", ["online", "monotone"])
def test_learning_curve_equals_per_snapshot_score(problem: lqrl.Problem, which: str,
                                                  online_run: LearningResult,
                                                  monotone_run: LearningResult) -> None:
    run = online_run if which == "online" else monotone_run
    times, scores = learning_curve(problem, run)
    np.testing.assert_array_equal(times, run.times)
    expected = [score(problem, run.policy(i)) for i in range(len(run.times))]
    np.testing.assert_allclose(scores, expected, rtol=1e-10)
    # The online learner's first snapshot applies u = −10 everywhere.
    if which == "online":
        assert scores[0] == pytest.approx(
            score(problem, lambda x: np.full((x.shape[0], 1), -10.0)), rel=1e-12)


def test_rollout_matches_independent_loop(problem: lqrl.Problem, design: LQRDesign) -> None:
    def policy(x: np.ndarray) -> np.ndarray:
        return design.policy(x, problem)

    out = rollout(problem, policy, [np.pi / 2, -10.0], duration=1.0)
    assert out["t"].shape == (201,) and out["x"].shape == (201, 2)
    assert out["u"].shape == (200, 1) and out["r"].shape == (200,)
    np.testing.assert_allclose(out["t"][-1], 1.0)
    np.testing.assert_allclose(out["x"][0], [np.pi / 2, -10.0])
    disc = problem.gamma ** np.arange(200)
    assert float(disc @ out["r"]) == pytest.approx(
        independent_return(problem, policy, np.array([np.pi / 2, -10.0]), 200), rel=1e-12)
    assert np.all(np.abs(out["u"]) <= 10.0)
    # The LQR policy brings the motor close to rest within a second.
    assert np.linalg.norm(out["x"][-1]) < 0.1 * np.linalg.norm(out["x"][0])
