"""The policy kind chosen by ``LSPIConfig.for_problem`` and what it promises on the cart-pole.

The rule (``lqrl.learning.defaults``): Algorithm 2 learns an LQR-plus-RBF
policy when the plant is the problem's own linear model and that model is
open-loop unstable, the paper's RBF policy otherwise. Instability is checked
here from the physics (the cart-pole's unstable pole), not from the library's
eigenvalues.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import lqrl
from lqrl import LSPIConfig
from lqrl.errors import InvalidParameterError
from lqrl.learning.algorithms import MonotoneOnlineLSPI, OnlineLSPI
from lqrl.learning.defaults import config_for_problem, default_policy
from lqrl.problems.cart_pole import CartPoleParameters, cart_pole_problem
from lqrl.problems.dc_motor import dc_motor_problem
from lqrl.problems.registry import PROBLEMS


def test_dc_motor_keeps_the_papers_policy() -> None:
    assert config_for_problem(dc_motor_problem()) == LSPIConfig()
    assert default_policy(dc_motor_problem()) == "rbf"


def test_unstable_linear_model_gets_the_lqr_part() -> None:
    params = CartPoleParameters()
    prob = cart_pole_problem(params)
    # the upright pole's open-loop pole, +sqrt((M + m) g / (M l)) > 0 (friction moves it a
    # little), is outside the unit circle once sampled: exp(p dt) > 1
    assert math.exp(params.unstable_pole * prob.dt) > 1.0
    assert prob.plant_is_model
    assert default_policy(prob) == "lqr+rbf"
    assert config_for_problem(prob).policy == "lqr+rbf"


@pytest.mark.parametrize("name", ["two_inertia", "three_mass"])
def test_stable_models_keep_the_rbf_policy(name: str) -> None:
    prob = PROBLEMS[name].problem()
    assert np.max(np.abs(np.linalg.eigvals(prob.A))) <= 1.0
    assert config_for_problem(prob).policy == "rbf"


def test_a_plant_that_is_not_the_model_keeps_the_rbf_policy() -> None:
    prob = PROBLEMS["pendulum_swingup"].problem()       # nonlinear plant, unstable model
    assert not prob.plant_is_model
    assert default_policy(prob) == "rbf"


def test_online_lspi_gets_the_rbf_policy_and_overrides_win() -> None:
    prob = cart_pole_problem()
    cfg = config_for_problem(prob, algorithm="online")
    assert cfg.policy == "rbf"
    OnlineLSPI(prob, cfg)                                # accepted by Algorithm 1
    assert config_for_problem(prob, policy="rbf").policy == "rbf"
    with pytest.raises(InvalidParameterError, match="algorithm"):
        config_for_problem(prob, algorithm="greedy")


def test_cart_pole_zero_start_is_the_saturated_lqr_and_stays_near_it() -> None:
    prob = cart_pole_problem()
    design = lqrl.discounted_lqr(prob)
    lqr_score = lqrl.score(prob, lambda x: design.policy(x, prob))
    cfg = LSPIConfig.for_problem(prob, duration=60.0)
    result = MonotoneOnlineLSPI(prob, cfg).learn(60.0, seed=0)
    # ϑ = 0 is the saturated LQR policy itself
    assert lqrl.score(prob, result.policy(0)) == pytest.approx(lqr_score, rel=1e-9)
    # the goal set for the default settings: within 2 % of the saturated LQR at the end
    assert lqrl.score(prob, result.policy()) >= lqr_score * 1.02


def test_time_budget_counts_the_update_cost_above_the_iterative_size() -> None:
    """Up to 1,000 unknowns a solve is an LU (2n³/3 flops), above it the Woodbury update
    of Γ⁻¹ (4 n² K_θ): the three-mass oscillator's 4⁶ grid (n = 12,288) then fits a
    2-h budget at 2e10 flop/s (600 solves: about 1,800 s; as LUs it would be 37,000 s)."""
    from lqrl.learning.defaults import config_for_problem, solve_flops
    from lqrl.learning.lstdq import ITERATIVE_SIZE
    from lqrl.problems.three_mass import three_mass_problem

    assert solve_flops(243, 100) == 2.0 * 243**3 / 3.0
    assert solve_flops(ITERATIVE_SIZE + 1, 100) == 4.0 * (ITERATIVE_SIZE + 1) ** 2 * 100
    problem = three_mass_problem()
    roomy = config_for_problem(problem, memory_budget=2**40, time_budget=7200.0)
    assert roomy.sizes == (4,) * 6
    tight = config_for_problem(problem, memory_budget=2**40, time_budget=1000.0)
    assert tight.sizes != (4,) * 6
