"""The DC motor of the paper (Sec. IV-A): model, bounds, reward, score grid."""

from __future__ import annotations

import control
import numpy as np
import pytest

import lqrl
from lqrl.problems.dc_motor import DCMotorParameters, dc_motor_system


def test_paper_matrices_to_printed_precision(problem: lqrl.Problem) -> None:
    # The paper prints A = [[1, 0.0049], [0, 0.9540]], B = [0.0021, 0.8505]^T.
    np.testing.assert_array_equal(np.round(problem.A, 4), [[1.0, 0.0049], [0.0, 0.9540]])
    np.testing.assert_array_equal(np.round(problem.B, 4), [[0.0021], [0.8505]])


def test_system_is_a_discrete_python_control_statespace(problem: lqrl.Problem) -> None:
    sys = problem.system
    assert isinstance(sys, control.StateSpace)
    assert sys.isdtime(strict=True)
    assert sys.dt == pytest.approx(0.005, abs=0)
    assert problem.dt == 0.005
    assert (sys.nstates, sys.ninputs) == (2, 1)


def test_zoh_matches_closed_form_from_physics() -> None:
    """Exact zero-order hold of the double-integrator-with-friction, by hand."""
    p = DCMotorParameters()
    dt = 0.005
    a = -(p.b / p.J + p.K**2 / (p.R * p.J))
    k = p.K / (p.R * p.J)
    e = np.exp(a * dt)
    A = np.array([[1.0, (e - 1.0) / a], [0.0, e]])
    B = np.array([[k * (e - 1.0 - a * dt) / a**2], [k * (e - 1.0) / a]])
    sys = dc_motor_system(p, dt)
    np.testing.assert_allclose(np.asarray(sys.A), A, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(np.asarray(sys.B), B, rtol=1e-10, atol=1e-14)
    # DESIGN.md's unrounded figures.
    np.testing.assert_allclose(A[0, 1], 0.004884, atol=5e-7)
    np.testing.assert_allclose(A[1, 1], 0.953961, atol=5e-7)
    np.testing.assert_allclose(B[:, 0], [0.002143, 0.850495], atol=5e-7)


def test_other_parameters_change_the_model() -> None:
    heavier = dc_motor_system(DCMotorParameters(J=2 * 3.24e-5))
    assert heavier.B[1, 0] < dc_motor_system().B[1, 0]
    assert dc_motor_system(dt=0.01).dt == 0.01


def test_bounds_reward_and_actions(problem: lqrl.Problem) -> None:
    np.testing.assert_allclose(problem.state_low, [-np.pi, -16 * np.pi])
    np.testing.assert_allclose(problem.state_high, [np.pi, 16 * np.pi])
    np.testing.assert_array_equal(problem.input_low, [-10.0])
    np.testing.assert_array_equal(problem.input_high, [10.0])
    np.testing.assert_array_equal(problem.actions, [[-10.0], [0.0], [10.0]])
    assert problem.gamma == 0.95
    x, u = np.array([1.5, -20.0]), np.array([3.0])
    assert problem.reward(x, u) == pytest.approx(-(5 * 1.5**2 + 0.01 * 20.0**2) - 0.01 * 9.0)


def test_paper_x0_grid() -> None:
    x0 = lqrl.problems.dc_motor.PAPER_X0
    assert x0.shape == (45, 2)
    angles = [-np.pi, -np.pi / 2, 0.0, np.pi / 2, np.pi]
    speeds = np.pi * np.array([-10, -5, -2, -1, 0, 1, 2, 5, 10])
    np.testing.assert_allclose(np.unique(x0[:, 0]), angles)
    np.testing.assert_allclose(np.unique(x0[:, 1]), speeds)
    assert len({tuple(r) for r in x0}) == 45
    assert not x0.flags.writeable
