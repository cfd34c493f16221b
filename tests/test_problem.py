"""The Problem object, for the DC motor and for a user's own linear system."""

from __future__ import annotations

import control
import numpy as np
import pytest

import lqrl
from lqrl.plants import LinearPlant


def _three_state_two_input() -> lqrl.Problem:
    A = np.array([[1.0, 0.1, 0.0], [0.0, 0.9, 0.1], [0.0, 0.0, 0.8]])
    B = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.2]])
    sys = control.ss(A, B, np.eye(3), np.zeros((3, 2)), 0.1)
    return lqrl.Problem(system=sys, Q=np.eye(3), R=0.1 * np.eye(2), gamma=0.9,
                        state_low=[-1, -2, -3], state_high=[1, 2, 3],
                        input_low=[-1, -2], input_high=[1, 2],
                        actions=[[-1, 0, 1], [-2, 2]])


def test_user_problem_any_number_of_states_and_inputs() -> None:
    p = _three_state_two_input()
    assert (p.nstates, p.ninputs, p.dt) == (3, 2, 0.1)
    # Level lists give their Cartesian product, first input slowest.
    assert p.n_actions == 6
    np.testing.assert_array_equal(p.actions[:3], [[-1, -2], [-1, 2], [0, -2]])
    # Default score grid: 5 points per dimension.
    assert p.eval_states.shape == (125, 3)
    np.testing.assert_allclose(p.eval_states.min(axis=0), p.state_low)
    np.testing.assert_allclose(p.eval_states.max(axis=0), p.state_high)
    design = lqrl.discounted_lqr(p)
    assert design.L.shape == (2, 3)
    assert design.delta_mon.shape == (2, 3)


def test_reward_batched_and_bound() -> None:
    p = _three_state_two_input()
    rng = np.random.default_rng(1)
    x = rng.uniform(p.state_low, p.state_high, (500, 3))
    u = rng.uniform(p.input_low, p.input_high, (500, 2))
    r = p.reward(x, u)
    expected = -np.sum(x * x, axis=1) - 0.1 * np.sum(u * u, axis=1)
    np.testing.assert_allclose(r, expected)
    bound = p.reward_bound()
    # Convex cost: the maximum is at a corner: |x|^2 + 0.1 |u|^2 at the far corner.
    assert bound == pytest.approx(1 + 4 + 9 + 0.1 * (1 + 4))
    assert np.all(-r <= bound)


def test_dc_motor_reward_bound(problem: lqrl.Problem) -> None:
    assert problem.reward_bound() == pytest.approx(
        5 * np.pi**2 + 0.01 * (16 * np.pi) ** 2 + 0.01 * 100)


def test_saturation_helpers(problem: lqrl.Problem) -> None:
    np.testing.assert_allclose(problem.saturate_state([10.0, -100.0]),
                               [np.pi, -16 * np.pi])
    np.testing.assert_allclose(problem.saturate_input([[25.0], [-3.0]]), [[10.0], [-3.0]])


def test_problem_is_read_only(problem: lqrl.Problem) -> None:
    with pytest.raises(AttributeError):
        problem.gamma = 0.5  # type: ignore[misc]
    for arr in (problem.state_low, problem.actions, problem.eval_states):
        assert not arr.flags.writeable


def test_plant_of_problem(problem: lqrl.Problem) -> None:
    plant = problem.plant()
    assert isinstance(plant, LinearPlant)
    assert plant.dt == problem.dt
    x = plant.reset(np.array([0.5, 1.0]))
    np.testing.assert_allclose(plant.step(np.array([2.0])),
                               problem.A @ x + problem.B @ [2.0])
