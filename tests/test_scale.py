"""Settings derived from a problem (lqrl.learning.defaults) and the 4- and 6-state problems' sizes.

The DC motor must get exactly the paper's settings; the other rules are
checked against what they promise (memory and time budgets, bounds on the
trial length and exploration time, at least one improvement sample per RBF),
with the closed-loop settling time recomputed here from a simulation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lqrl import LSPIConfig
from lqrl.control.lqr import discounted_lqr
from lqrl.errors import InvalidParameterError
from lqrl.learning.defaults import config_for_problem, score_state_grid, settling_time
from lqrl.learning.run_size import estimate_run_size
from lqrl.problems.cart_pole import cart_pole_problem
from lqrl.problems.dc_motor import dc_motor_problem
from lqrl.problems.registry import PROBLEMS
from lqrl.problems.three_mass import three_mass_problem


def test_dc_motor_gets_exactly_the_papers_settings() -> None:
    cfg = config_for_problem(dc_motor_problem())
    assert cfg == LSPIConfig()
    assert cfg.sizes == (9, 9)


def test_settling_time_matches_a_closed_loop_simulation() -> None:
    prob = cart_pole_problem()
    design = discounted_lqr(prob)
    acl = prob.A - prob.B @ np.atleast_2d(design.K)
    # the slowest mode: start on its eigenvector and count steps to 2 %
    vals, vecs = np.linalg.eig(acl)
    v = vecs[:, np.argmax(np.abs(vals))]
    x, k = v.copy(), 0
    while np.linalg.norm(x) > 0.02 * np.linalg.norm(v):
        x, k = acl @ x, k + 1
    assert abs(settling_time(prob) - k * prob.dt) <= prob.dt


def test_cart_pole_settings_follow_the_rules() -> None:
    prob = cart_pole_problem()
    cfg = config_for_problem(prob, duration=600.0)
    assert cfg.sizes == PROBLEMS["cart_pole"].sizes
    n_rbf = math.prod(cfg.sizes)
    assert cfg.n_samples >= n_rbf
    assert 0.5 <= cfg.trial_length <= 600.0 / 400     # at least the paper's 400 trials
    assert cfg.trial_length % 0.5 == 0
    # exploration lasts at least the paper's third of the run and at most two thirds
    assert 200.0 <= cfg.epsilon_final_time <= 400.0
    # a run half as long explores half as long
    half = config_for_problem(prob, duration=300.0)
    assert half.epsilon_final_time == pytest.approx(cfg.epsilon_final_time / 2)


def test_budgets_shrink_the_grid() -> None:
    prob = three_mass_problem()
    budget = 256 * 2**20
    cfg = config_for_problem(prob, memory_budget=budget)
    n_rbf = math.prod(cfg.sizes)
    size = estimate_run_size(cfg.sizes, prob.n_actions, prob.ninputs, cfg.n_samples,
                             int(600.0 / cfg.snapshot_interval) + 2, True)
    assert size.bytes <= budget
    assert max(cfg.sizes) - min(cfg.sizes) <= 1            # shrunk evenly
    assert cfg.sizes != PROBLEMS["three_mass"].sizes
    assert n_rbf < math.prod(PROBLEMS["three_mass"].sizes)
    # a tighter time budget gives a smaller or equal grid
    fast = config_for_problem(prob, memory_budget=budget, time_budget=300.0)
    assert math.prod(fast.sizes) <= n_rbf


def test_overrides_and_explicit_sizes_win() -> None:
    cfg = config_for_problem(cart_pole_problem(), sizes=(3, 3, 3, 3), k_theta=50)
    assert cfg.sizes == (3, 3, 3, 3) and cfg.k_theta == 50
    assert cfg.n_samples == 1000


@pytest.mark.parametrize("kwargs, name", [
    ({"duration": -1.0}, "duration"),
    ({"memory_budget": 0}, "memory_budget"),
    ({"memory_budget": 1000}, "memory_budget"),
    ({"time_budget": 0.0}, "time_budget"),
])
def test_bad_arguments_name_the_parameter(kwargs: dict[str, object], name: str) -> None:
    with pytest.raises(InvalidParameterError, match=name):
        config_for_problem(cart_pole_problem(), **kwargs)


def test_not_a_problem_is_refused() -> None:
    with pytest.raises(InvalidParameterError, match="problem"):
        config_for_problem("cart_pole")  # type: ignore[arg-type]


def test_score_state_grid_is_tractable() -> None:
    prob = three_mass_problem()
    np.testing.assert_array_equal(score_state_grid(prob), prob.eval_states)
    small = score_state_grid(prob, max_states=20)
    assert 1 <= len(small) <= 20
    assert np.all(small >= prob.state_low) and np.all(small <= prob.state_high)
    assert len(np.unique(small, axis=0)) == len(small)
    with pytest.raises(InvalidParameterError, match="max_states"):
        score_state_grid(prob, max_states=0)
