"""Held actions and action levels (lqrl.learning.decisions), and the rule by which
``LSPIConfig.for_problem`` derives them."""

from __future__ import annotations

import math

import numpy as np
import pytest

import lqrl
from lqrl.errors import InvalidParameterError
from lqrl.learning.decisions import (
    HeldInputPlant,
    held_problem,
    learner_problem,
    with_action_levels,
)
from lqrl.learning.defaults import default_decisions
from lqrl.problems.dc_motor import dc_motor_problem


@pytest.fixture(scope="module")
def pendulum() -> lqrl.Problem:
    return lqrl.get_problem("pendulum_swingup")


def test_the_held_model_is_the_model_stepped_hold_times() -> None:
    problem = dc_motor_problem()
    held = held_problem(problem, 4)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, u = rng.normal(size=2), rng.normal(size=1)
        y = x.copy()
        for _ in range(4):
            y = problem.A @ y + problem.B @ u
        np.testing.assert_allclose(held.A @ x + held.B @ u, y, rtol=1e-12, atol=1e-12)
    assert held.dt == pytest.approx(4 * problem.dt)
    assert held.gamma == pytest.approx(problem.gamma**4)
    weight = sum(problem.gamma**i for i in range(4))
    np.testing.assert_allclose(held.Q, weight * problem.Q)
    np.testing.assert_allclose(held.R, weight * problem.R)
    assert held_problem(problem, 1) is problem


def test_the_held_reward_is_the_discounted_sum_to_first_order(pendulum: lqrl.Problem) -> None:
    def error(x0: list[float], v: float, hold: int) -> float:
        """|c ρ(x0, u) - Σ_i γ^i ρ(x_i, u)| over one held action on the plant."""
        u = np.array([v])
        with pendulum.plant() as plant:
            x, exact = plant.reset(np.array(x0)), 0.0
            for i in range(hold):
                exact += pendulum.gamma**i * pendulum.reward(x, u)
                x = plant.step(u)
        return abs(held_problem(pendulum, hold).reward(np.array(x0), u) - exact)

    # at rest upright with no input nothing moves: exact
    assert error([0.0, 0.0], 0.0, 3) < 1e-12
    # from a moving state the error is first order in the time: Σ_i γ^i i ∝ 1 for
    # two samples, 3 for three (to within the curvature of the motion)
    ratio = error([0.5, 2.0], 1.5, 3) / error([0.5, 2.0], 1.5, 2)
    assert 2.5 < ratio < 3.5


def test_the_held_plant_steps_the_plant_hold_times(pendulum: lqrl.Problem) -> None:
    with pendulum.plant() as inner, pendulum.plant() as reference:
        held = HeldInputPlant(inner, 3)
        lqrl.check_plant(held)
        assert held.dt == pytest.approx(3 * pendulum.dt)
        x = held.reset(np.array([-math.pi, 0.0]))
        y = reference.reset(np.array([-math.pi, 0.0]))
        for u in (3.0, -3.0, 1.5):
            x = held.step(np.array([u]))
            for _ in range(3):
                y = reference.step(np.array([u]))
            np.testing.assert_array_equal(x, y)
    with pytest.raises(InvalidParameterError, match="hold"):
        HeldInputPlant(inner, 0)


def test_action_levels_are_equidistant_per_input(pendulum: lqrl.Problem) -> None:
    five = with_action_levels(pendulum, 5)
    np.testing.assert_allclose(five.actions[:, 0], [-3.0, -1.5, 0.0, 1.5, 3.0])
    assert five.periodic == pendulum.periodic and five.dt == pendulum.dt
    assert with_action_levels(pendulum, None) is pendulum
    with pytest.raises(InvalidParameterError, match="action_levels"):
        lqrl.LSPIConfig(action_levels=1)
    with pytest.raises(InvalidParameterError, match="hold"):
        lqrl.LSPIConfig(hold=0)


def test_a_learner_with_held_actions_decides_every_hold_samples(pendulum: lqrl.Problem) -> None:
    cfg = lqrl.LSPIConfig(sizes=(5, 5), hold=3, action_levels=5, trial_length=0.3,
                          snapshot_interval=0.6)
    learner = lqrl.OnlineLSPI(pendulum, cfg)
    assert learner.problem.dt == pytest.approx(0.015) and learner.problem.n_actions == 5
    first = learner.learn(1.2, seed=3)
    second = lqrl.OnlineLSPI(pendulum, cfg).learn(1.2, seed=3)
    assert first.n_steps == 80                        # 1.2 s of 15-ms decisions
    np.testing.assert_array_equal(first.params, second.params)   # seeded: identical
    np.testing.assert_allclose(first.times, [0.0, 0.6, 1.2])
    # the learned policy is applied at the problem's own sampling period
    assert lqrl.score(pendulum, first.policy()) < 0
    # with hold = 1 and no levels the learner sees the problem itself
    assert learner_problem(pendulum, lqrl.LSPIConfig(sizes=(5, 5))) is pendulum


def test_the_rule_holds_decisions_only_off_the_model_and_above_the_papers_gamma(
        pendulum: lqrl.Problem) -> None:
    # γ = 0.98: ⌈ln 0.95 / ln 0.98⌉ = 3 samples per decision, {-3, 0, 3} -> 5 levels
    assert default_decisions(pendulum) == (3, 5)
    assert 0.98**3 <= 0.95 < 0.98**2
    cfg = lqrl.LSPIConfig.for_problem(pendulum, duration=300.0, algorithm="online")
    assert (cfg.hold, cfg.action_levels) == (3, 5)
    # the paper's DC motor (γ = 0.95) and a linear model (the cart-pole, γ = 0.98) keep
    # a decision every sample among their own actions
    assert default_decisions(dc_motor_problem()) == (1, None)
    assert default_decisions(lqrl.get_problem("cart_pole")) == (1, None)
    assert lqrl.LSPIConfig.for_problem(dc_motor_problem()) == lqrl.LSPIConfig()
    # a nonlinear plant with the paper's discount keeps them too
    slow = lqrl.problems.pendulum.pendulum_swingup_problem(gamma=0.95)
    assert default_decisions(slow) == (1, None)
    # overrides win, and the budget counts the learner's actions
    assert lqrl.LSPIConfig.for_problem(pendulum, hold=1, action_levels=None).hold == 1
