"""Plants that differ from their model (lqrl.problems.mismatch)."""

from __future__ import annotations

import numpy as np
import pytest

import lqrl
from lqrl.problems import mismatch as mm
from lqrl.problems.dc_motor import DCMotorParameters, dc_motor_system


def _step(problem: lqrl.Problem, x: np.ndarray, u: float) -> np.ndarray:
    with problem.plant() as plant:
        plant.reset(np.asarray(x, dtype=float))
        return plant.step(np.array([u]))


def test_continuous_model_reproduces_the_discrete_model(problem: lqrl.Problem) -> None:
    Ac, Bc = mm.continuous_model(problem)
    p = DCMotorParameters()
    np.testing.assert_allclose(Ac, [[0, 1], [0, -(p.b / p.J + p.K**2 / (p.R * p.J))]],
                               rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(Bc[:, 0], [0, p.K / (p.R * p.J)], rtol=1e-7, atol=1e-6)


def _rk4_rtol(problem: lqrl.Problem, inertia: float = 1.0) -> float:
    """RK4's relative error on a held-input step, (λ dt)^4 / 24 for the fastest pole λ
    (one substep: h λ <= 1)."""
    z = float(np.max(np.abs(np.linalg.eigvals(mm.continuous_model(problem)[0])))) / inertia
    return (z * problem.dt) ** 4 / 24


def test_a_neutral_variant_is_the_model(problem: lqrl.Problem) -> None:
    x = np.array([0.5, 3.0])
    np.testing.assert_allclose(_step(mm.mismatched(problem), x, 4.0),
                               problem.A @ x + problem.B[:, 0] * 4.0,
                               rtol=_rk4_rtol(problem), atol=1e-12)


def test_heavier_motor_steps_as_the_heavier_motors_model(problem: lqrl.Problem) -> None:
    heavy = dc_motor_system(DCMotorParameters(J=4 * 3.24e-5))
    x = np.array([0.5, 3.0])
    np.testing.assert_allclose(_step(mm.heavier(problem, 4.0), x, 4.0),
                               np.asarray(heavy.A) @ x + np.asarray(heavy.B)[:, 0] * 4.0,
                               rtol=_rk4_rtol(problem, 4.0), atol=1e-12)


def test_weaker_actuator_and_dead_zone_scale_the_input(problem: lqrl.Problem) -> None:
    zero = np.zeros(2)
    tol = _rk4_rtol(problem) * np.abs(problem.B[:, 0] * 10.0).max()   # relative to the step
    np.testing.assert_allclose(_step(mm.weaker_actuator(problem, 0.6), zero, 10.0),
                               0.6 * problem.B[:, 0] * 10.0, rtol=0, atol=tol)
    zone = mm.dead_zone(problem, 2.0)
    np.testing.assert_array_equal(_step(zone, zero, 1.5), zero)       # inside: nothing
    np.testing.assert_allclose(_step(zone, zero, -5.0), problem.B[:, 0] * -3.0,
                               rtol=0, atol=tol)


def test_coulomb_friction_opposes_the_motion(problem: lqrl.Problem) -> None:
    level = 1.0        # volts
    x = np.array([0.0, 10.0])
    free = problem.A @ x
    rubbed = _step(mm.coulomb(problem, level), x, 0.0)
    # |v| >> speed: the friction acts as -level volts held over the period
    np.testing.assert_allclose(rubbed, free - problem.B[:, 0] * level, rtol=1e-6)
    assert _step(mm.coulomb(problem, level), -x, 0.0)[1] == pytest.approx(-rubbed[1])


def test_mismatched_motor_is_heavier_with_friction_in_volts() -> None:
    prob = mm.mismatched_motor()
    p = DCMotorParameters()
    heavy = dc_motor_system(DCMotorParameters(J=5 * p.J))
    x = np.array([0.0, 20.0])
    volts = 5e-3 * p.R / p.K
    np.testing.assert_allclose(_step(prob, x, 0.0),
                               np.asarray(heavy.A) @ x - np.asarray(heavy.B)[:, 0] * volts,
                               rtol=1e-6)
    assert not prob.plant_is_model and prob.A is not None
    np.testing.assert_array_equal(prob.A, lqrl.dc_motor_problem().A)   # the model is kept


def test_variants_batch_step_like_they_step(problem: lqrl.Problem) -> None:
    prob = mm.mismatched(problem, inertia=2.0, dead_zone=0.5, coulomb=0.3, actuator_gain=0.8)
    xs = np.array([[0.1, 2.0], [-1.0, -0.01], [3.0, 40.0]])
    us = np.array([[3.0], [0.2], [-10.0]])
    with prob.plant() as plant:
        batch = plant.batch_step(xs, us)
    for x, u, want in zip(xs, us, batch):
        np.testing.assert_allclose(_step(prob, x, u[0]), want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(("call", "name"), [
    (lambda p: mm.heavier(p, 0.0), "inertia"),
    (lambda p: mm.weaker_actuator(p, -1.0), "actuator_gain"),
    (lambda p: mm.dead_zone(p, -0.1), "dead_zone"),
    (lambda p: mm.coulomb(p, 1.0, velocity=5), "velocity"),
    (lambda p: mm.heavier(p, 2.0, rows=[7]), "rows"),
    (lambda p: mm.heavier(mm.heavier(p, 2.0), 2.0), "problem"),
])
def test_bad_variants_are_refused_by_name(problem: lqrl.Problem, call, name: str) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match=name):
        call(problem)
