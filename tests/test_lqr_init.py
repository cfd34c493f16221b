"""LQR-seeded initial policies (LSPIConfig(init="lqr"))."""

from __future__ import annotations

import numpy as np
import pytest

import lqrl
from lqrl.learning.seeding import lqr_q_parameters


@pytest.fixture(scope="module")
def problem() -> lqrl.Problem:
    return lqrl.dc_motor_problem()


@pytest.fixture(scope="module")
def lqr_score(problem: lqrl.Problem) -> float:
    design = lqrl.discounted_lqr(problem)
    return lqrl.score(problem, lambda x: design.policy(x, problem))


def test_monotone_lqr_init_starts_near_lqr_and_never_falls_far_below(
        problem: lqrl.Problem, lqr_score: float) -> None:
    res = lqrl.MonotoneOnlineLSPI(problem, lqrl.LSPIConfig(init="lqr")).learn(100.0, seed=2)
    scores = lqrl.learning_curve(problem, res)[1]
    # the initial policy is a monotone RBF fit of sat(L x): within 0.5 % of it ...
    assert abs(scores[0] - lqr_score) <= 0.005 * abs(lqr_score)
    # ... and learning never loses more than 1 % of it (zero init: −500 at t = 0)
    assert scores.min() >= lqr_score - 0.01 * abs(lqr_score)
    C = lqrl.policies.monotonicity_constraints((9, 9), res.delta_mon)
    assert np.all(C @ res.params[0].ravel() <= 1e-7)


def test_online_lqr_init_starts_from_the_greedy_policy_of_the_lqr_q_function(
        problem: lqrl.Problem, lqr_score: float) -> None:
    res = lqrl.OnlineLSPI(problem, lqrl.LSPIConfig(init="lqr")).learn(30.0, seed=2)
    scores = lqrl.learning_curve(problem, res)[1]
    quantized = lqrl.score(problem, lambda x: problem.actions[np.argmin(np.abs(
        np.clip(lqrl.discounted_lqr(problem).policy(x), -10, 10) - problem.actions[:, 0]),
        axis=1)])
    # a greedy policy over {-10, 0, 10} cannot beat continuous LQR by much; it starts
    # near the quantized LQR policy (-229.5) instead of at u = -10 everywhere (-1092)
    assert abs(scores[0] - quantized) <= 0.01 * abs(quantized)
    assert scores.min() >= lqr_score - 0.03 * abs(lqr_score)


def test_lqr_q_parameters_fit_the_lqr_q_function(problem: lqrl.Problem) -> None:
    design = lqrl.discounted_lqr(problem)
    grid = lqrl.learning.basis.RBFGrid(problem.state_low, problem.state_high, (9, 9))
    rng = np.random.default_rng(0)
    samples = rng.uniform(problem.state_low, problem.state_high, (1000, 2))
    theta = lqr_q_parameters(problem, design, grid, samples)
    assert theta.shape == (3, 81)
    # near the origin the LQR action is small: Q is largest for u = 0 there
    q0 = grid(np.zeros(2)) @ theta.T
    assert int(np.argmax(q0)) == 1
    # far on the positive side the LQR action saturates at -10: Q prefers u = -10
    q_far = grid(np.array([2.5, 20.0])) @ theta.T
    assert int(np.argmax(q_far)) == 0


def test_bad_init_is_refused() -> None:
    with pytest.raises(lqrl.InvalidParameterError, match="init"):
        lqrl.LSPIConfig(init="random")
    with pytest.raises(lqrl.InvalidParameterError, match="init_weight"):
        lqrl.LSPIConfig(init="lqr", init_weight=0.0)
