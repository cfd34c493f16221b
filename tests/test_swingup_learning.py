"""Online LSPI with the settings ``LSPIConfig.for_problem`` derives swings the pendulum up.

Bounds from first principles: the saturated LQR of the upright linearisation
(simulated here) does not swing up, so a learned policy that does and that
scores better than it on the 28-state grid has learned what the LQR misses.
The full measurement (20 seeds × 300 s) is ``benchmarks/pendulum_swingup.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import lqrl
from lqrl.evaluation import distance_to_equilibrium, holds_equilibrium

DOWN = (-math.pi, 0.0)


@pytest.fixture(scope="module")
def problem() -> lqrl.Problem:
    return lqrl.get_problem("pendulum_swingup")


@pytest.fixture(scope="module")
def saturated_lqr(problem: lqrl.Problem):
    gain = lqrl.discounted_lqr(problem).L
    return lambda x: np.clip(np.atleast_2d(x) @ gain.T, -3.0, 3.0)


def test_the_swing_up_check_tells_the_lqr_from_a_swing_up(problem: lqrl.Problem,
                                                         saturated_lqr) -> None:
    assert not holds_equilibrium(problem, saturated_lqr, DOWN, states=[0])
    energy = lqrl.problems.pendulum.energy_swingup_policy(problem)
    assert holds_equilibrium(problem, energy, DOWN, states=[0])
    # the angle is measured the short way round: -π + 0.1 is 0.1 from -π, π - 0.1 from 0
    d = distance_to_equilibrium(problem, [[math.pi - 0.1, 2.0], [-math.pi + 0.1, -1.0]])
    np.testing.assert_allclose(d, [[math.pi - 0.1, 2.0], [math.pi - 0.1, 1.0]])
    with pytest.raises(lqrl.InvalidParameterError, match="hold"):
        holds_equilibrium(problem, energy, DOWN, duration=1.0, hold=2.0)


def test_derived_online_learning_swings_up_and_beats_the_saturated_lqr(
        problem: lqrl.Problem, saturated_lqr) -> None:
    duration = 200.0
    config = lqrl.LSPIConfig.for_problem(problem, duration=duration, algorithm="online")
    assert (config.hold, config.action_levels) == (3, 5)
    result = lqrl.OnlineLSPI(problem, config).learn(duration, seed=0)
    policy = result.policy()
    with problem.plant() as plant:
        learned = lqrl.score(problem, policy, plant=plant)
        lqr = lqrl.score(problem, saturated_lqr, plant=plant)
    assert holds_equilibrium(problem, policy, DOWN, duration=5.0, hold=1.0, tolerance=0.2,
                             states=[0])
    assert learned > lqr
    assert learned < 0.0
