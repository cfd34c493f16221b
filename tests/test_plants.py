"""The plant contract, the linear plant, and plant specifications."""

from __future__ import annotations

import control
import numpy as np
import pytest

import lqrl
from lqrl import LinearPlant, Plant, check_plant
from lqrl.plants.spec import make_plant


def test_linear_plant_passes_conformance(problem: lqrl.Problem) -> None:
    plant = problem.plant()
    assert isinstance(plant, Plant)
    check_plant(plant)
    check_plant(plant, rng=np.random.default_rng(123), steps=10)
    check_plant(plant, close=True)


def test_step_is_the_discrete_model(problem: lqrl.Problem) -> None:
    rng = np.random.default_rng(0)
    with problem.plant() as plant:
        x = plant.reset(np.array([0.2, -3.0]))
        for _ in range(20):
            u = rng.uniform(-10, 10, 1)
            expected = problem.A @ x + problem.B @ u
            x = plant.step(u)
            np.testing.assert_allclose(x, expected, rtol=1e-14)
    assert plant.dt == problem.dt
    lo, hi = plant.state_bounds
    np.testing.assert_array_equal(lo, problem.state_low)
    np.testing.assert_array_equal(hi, problem.state_high)


def test_state_is_saturated_after_every_step(problem: lqrl.Problem) -> None:
    plant = problem.plant()
    plant.reset(np.array([np.pi, 16 * np.pi]))
    for _ in range(5):
        x = plant.step(np.array([10.0]))
        np.testing.assert_array_equal(x, [np.pi, 16 * np.pi])  # clipped, not wrapped
    plant.reset(np.array([-np.pi, -16 * np.pi]))
    np.testing.assert_array_equal(plant.step(np.array([-10.0])), [-np.pi, -16 * np.pi])
    # Inside the box nothing is clipped.
    plant.reset(np.zeros(2))
    np.testing.assert_allclose(plant.step(np.array([10.0])), problem.B[:, 0] * 10.0)


@pytest.mark.parametrize("u", [10.0 + 1e-9, -10.5, 100.0])
def test_input_outside_bounds_is_an_error_not_clipped(problem: lqrl.Problem, u: float) -> None:
    plant = problem.plant()
    plant.reset(np.zeros(2))
    with pytest.raises(lqrl.InvalidParameterError, match=r"^u: expected"):
        plant.step(np.array([u]))
    # The state did not move.
    np.testing.assert_allclose(plant.step(np.array([0.0])), [0.0, 0.0])


@pytest.mark.parametrize("x0", [[4.0, 0.0], [0.0, -60.0], [np.nan, 0.0]])
def test_initial_state_outside_bounds_is_an_error(problem: lqrl.Problem, x0: list) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match="x0"):
        problem.plant().reset(np.array(x0))


def test_wrong_shapes_are_errors(problem: lqrl.Problem) -> None:
    plant = problem.plant()
    with pytest.raises(lqrl.InvalidParameterError, match=r"x0: expected shape \(2,\)"):
        plant.reset(np.zeros(3))
    plant.reset(np.zeros(2))
    with pytest.raises(lqrl.InvalidParameterError, match=r"u: expected shape \(1,\)"):
        plant.step(np.zeros(2))


def test_non_finite_state_is_a_plant_error() -> None:
    # 1e308 + 1e308 overflows to inf before saturation could hide it.
    sys = control.ss([[1e308, 1e308], [0.0, 1.0]], [[1.0], [0.0]], np.eye(2), np.zeros((2, 1)),
                     0.1)
    plant = LinearPlant(sys, [-1, -1], [1, 1], [-1], [1])
    plant.reset(np.array([1.0, 1.0]))
    with np.errstate(over="ignore"), pytest.raises(lqrl.PlantError, match="non-finite"):
        plant.step(np.array([0.0]))


def test_conformance_check_catches_a_clipping_plant(problem: lqrl.Problem) -> None:
    class Clipping(LinearPlant):
        def step(self, u: np.ndarray) -> np.ndarray:
            lo, hi = self.input_bounds
            return super().step(np.clip(np.asarray(u, dtype=float).reshape(-1), lo, hi))

    plant = Clipping(problem.system, problem.state_low, problem.state_high,
                     problem.input_low, problem.input_high)
    with pytest.raises(lqrl.InvalidParameterError, match=r"\[step-rejects-bad-u\] .* "
                       r"above input_high\) was accepted \(docs/plants.md#errors\)"):
        check_plant(plant)


def test_make_plant_linear(problem: lqrl.Problem) -> None:
    plant = make_plant("linear", problem)
    assert isinstance(plant, LinearPlant)
    with pytest.raises(lqrl.InvalidParameterError, match="plant"):
        make_plant("quantum", problem)
