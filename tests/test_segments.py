"""The loop acts in segments between events: what a per-step loop did must still hold.

Found by an independent review of the segmented loop: a LinearPlant subclass
with its own step() must be stepped by it, and a run stopped by a bad plant
state must count its steps as the per-step loop did.
"""

from __future__ import annotations

import numpy as np
import pytest

import lqrl
from lqrl.plants import LinearPlant


class _Disturbed(LinearPlant):
    """A LinearPlant subclass with its own step (a constant load disturbance)."""

    calls = 0

    def step(self, u: np.ndarray) -> np.ndarray:
        type(self).calls += 1
        x = super().step(u)
        self._x = np.clip(x + np.array([0.05, 0.0]), self._slo, self._shi)
        return self._x.copy()


def test_a_linear_plant_subclass_with_its_own_step_is_stepped_by_its_step() -> None:
    problem = lqrl.dc_motor_problem()
    runs = []
    for compiled in (True, False):
        _Disturbed.calls = 0
        plant = _Disturbed(problem.system, problem.state_low, problem.state_high,
                           problem.input_low, problem.input_high)
        cfg = lqrl.LSPIConfig(sizes=(5, 5), compiled=compiled)
        runs.append(lqrl.OnlineLSPI(problem, cfg, plant=plant).learn(3.0, seed=0))
        assert _Disturbed.calls == 600, f"compiled={compiled}: step() called {_Disturbed.calls}x"
    np.testing.assert_allclose(runs[0].params, runs[1].params, rtol=1e-9, atol=1e-9)


class _NaNPlant:
    """The docs/errors.md example: the first state turns NaN at step ``bad``."""

    def __init__(self, problem: lqrl.Problem, bad: int) -> None:
        self._plant, self._bad, self._k = problem.plant(), bad, -1
        self.dt = self._plant.dt
        self.state_bounds, self.input_bounds = self._plant.state_bounds, self._plant.input_bounds

    def reset(self, x0: np.ndarray) -> np.ndarray:
        return self._plant.reset(x0)

    def step(self, u: np.ndarray) -> np.ndarray:
        x, self._k = self._plant.step(u), self._k + 1
        return np.array([np.nan, x[1]]) if self._k == self._bad else x

    def close(self) -> None:
        self._plant.close()


def test_partial_result_counts_the_steps_until_the_bad_state_was_detected() -> None:
    problem = lqrl.dc_motor_problem()
    with pytest.raises(lqrl.PlantError, match="at step 1234") as e:
        lqrl.OnlineLSPI(problem, lqrl.LSPIConfig(sizes=(5, 5)),
                        plant=_NaNPlant(problem, 1234)).learn(20.0, seed=0)
    # the bad state is found when the block ending at step 1300 is accumulated; the
    # per-step loop counted 1300 steps then, as docs/errors.md shows
    assert e.value.partial_result.n_steps == 1300


class _Overflowing(LinearPlant):
    """Raises PlantError from step() at its second step (like an overflow would)."""

    def step(self, u: np.ndarray) -> np.ndarray:
        if self._k == 1:
            raise lqrl.PlantError("overflow at step 1")
        return super().step(u)


@pytest.mark.parametrize("compiled", [True, False])
def test_a_plant_error_inside_a_segment_counts_the_steps_made(compiled: bool) -> None:
    problem = lqrl.dc_motor_problem()
    plant = _Overflowing(problem.system, problem.state_low, problem.state_high,
                         problem.input_low, problem.input_high)
    cfg = lqrl.LSPIConfig(sizes=(5, 5), compiled=compiled)
    with pytest.raises(lqrl.PlantError, match="overflow at step 1") as e:
        lqrl.OnlineLSPI(problem, cfg, plant=plant).learn(3.0, seed=0)
    assert e.value.partial_result.n_steps == 1
