"""Scores on the plant: the given plant is what is simulated, not the model."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import control
import numpy as np
import pytest

import lqrl
from lqrl.problems.dc_motor import DCMotorParameters, dc_motor_system
from lqrl.training import TrainConfig, run_experiment, write_run


def _heavier_plant(problem: lqrl.Problem) -> lqrl.LinearPlant:
    """The DC motor with five times the inertia: another system than the model."""
    sys = dc_motor_system(DCMotorParameters(J=5 * 3.24e-5))
    return lqrl.LinearPlant(sys, problem.state_low, problem.state_high, problem.input_low,
                            problem.input_high)


def _independent_score(problem: lqrl.Problem, sys: control.StateSpace, policy, steps: int
                       ) -> float:
    """Mean discounted return on ``sys`` with state saturation, written out here."""
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    total = []
    for x0 in problem.eval_states:
        x, ret, disc = np.array(x0, dtype=float), 0.0, 1.0
        for _ in range(steps):
            u = np.clip(policy(x[None, :])[0], problem.input_low, problem.input_high)
            ret += disc * float(-(x @ problem.Q @ x) - u @ problem.R @ u)
            x = np.clip(A @ x + B @ u, problem.state_low, problem.state_high)
            disc *= problem.gamma
        total.append(ret)
    return float(np.mean(total))


def test_score_on_a_plant_simulates_that_plant(problem: lqrl.Problem,
                                               design: lqrl.LQRDesign) -> None:
    def lqr(x: np.ndarray) -> np.ndarray:
        return design.policy(x, problem)

    on_model = lqrl.score(problem, lqr)
    same = lqrl.score(problem, lqr, plant=problem.plant())
    assert same == pytest.approx(on_model, abs=1e-9)        # the model, step by step
    plant = _heavier_plant(problem)
    on_plant = lqrl.score(problem, lqr, plant=plant)
    want = _independent_score(problem, dc_motor_system(DCMotorParameters(J=5 * 3.24e-5)), lqr,
                              lqrl.horizon(problem))
    assert on_plant == pytest.approx(want, abs=1e-9)
    assert abs(on_plant - on_model) > 1.0                    # the heavier motor scores lower


def test_train_scores_on_model_and_plant_when_they_differ(problem: lqrl.Problem,
                                                          tmp_path: Path) -> None:
    config = TrainConfig(algorithm="monotone", duration=10.0, seed=1)
    plant = _heavier_plant(problem)
    result = run_experiment(config, problem, plant)
    assert result.scores is not None and result.scores_plant is not None
    assert result.scores_plant.shape == result.scores.shape
    assert not np.allclose(result.scores_plant, result.scores)
    final = result.learning.policy(-1)
    assert result.scores_plant[-1] == pytest.approx(lqrl.score(problem, final, plant=plant),
                                                    abs=1e-9)
    out = write_run(result, tmp_path / "run")
    with open(out / "curve.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["time_s", "score", "score_plant"]
    info = json.loads((out / "run.json").read_text())
    assert info["final_score_plant"] == pytest.approx(result.scores_plant[-1])


def test_score_on_model_only_and_a_linear_plant_of_the_model(problem: lqrl.Problem) -> None:
    config = TrainConfig(algorithm="online", duration=5.0, seed=0, score_on="model")
    result = run_experiment(config, problem, _heavier_plant(problem))
    assert result.scores_plant is None
    auto = run_experiment(TrainConfig(algorithm="online", duration=5.0, seed=0), problem,
                          problem.plant())
    assert auto.scores_plant is None                      # the model itself: one score
    with pytest.raises(lqrl.InvalidParameterError, match="score_on"):
        TrainConfig(score_on="everywhere")
    # asked for plant scores without a plant: the problem's own plant, i.e. the model here
    own = run_experiment(TrainConfig(algorithm="online", duration=5.0, seed=0,
                                     score_on="both"), problem)
    np.testing.assert_allclose(own.scores_plant, own.scores, rtol=0, atol=1e-9)


class _OneAtATime:
    """A plant that only steps one state at a time (no batch capability)."""

    def __init__(self, inner: lqrl.Plant) -> None:
        self._inner = inner
        self.dt, self.state_bounds, self.input_bounds = (inner.dt, inner.state_bounds,
                                                         inner.input_bounds)

    def reset(self, x0: np.ndarray) -> np.ndarray:
        return self._inner.reset(x0)

    def step(self, u: np.ndarray) -> np.ndarray:
        return self._inner.step(u)

    def close(self) -> None:
        self._inner.close()


def test_batched_nonlinear_scoring_equals_one_state_at_a_time() -> None:
    problem = lqrl.get_problem("pendulum_swingup")
    plant = problem.plant()
    rng = np.random.default_rng(5)
    x = rng.uniform(problem.state_low, problem.state_high, (40, 2))
    u = rng.uniform(problem.input_low, problem.input_high, (40, 1))
    one = np.array([(plant.reset(a), plant.step(b))[1] for a, b in zip(x, u)])
    np.testing.assert_allclose(plant.batch_step(x, u), one, rtol=0, atol=1e-12)
    design = lqrl.discounted_lqr(problem)

    def lqr(s: np.ndarray) -> np.ndarray:
        return design.policy(s, problem)

    states = problem.eval_states[::4]
    batched = lqrl.score(problem, lqr, states)                 # the problem's own plant
    single = lqrl.score(problem, lqr, states, plant=_OneAtATime(problem.plant()))
    assert batched == pytest.approx(single, abs=1e-8)


def test_rollout_follows_the_problem_s_own_plant() -> None:
    problem = lqrl.get_problem("pendulum_swingup")

    def zero(x: np.ndarray) -> np.ndarray:
        return np.zeros((len(x), 1))

    # hanging down at rest is an equilibrium of the pendulum, not of its upright model
    traj = lqrl.rollout(problem, zero, [-np.pi, 0.0], 2.0)
    assert np.all(np.abs(np.abs(traj["x"][:, 0]) - np.pi) < 1e-9)
    assert np.all(np.abs(traj["x"][:, 1]) < 1e-9)
    plant = problem.plant()
    given = lqrl.rollout(problem, zero, [-3.0, 1.0], 1.0, plant=plant)
    plant.reset(np.array([-3.0, 1.0]))
    manual = [plant.step(np.zeros(1)) for _ in range(200)]
    np.testing.assert_allclose(given["x"][1:], manual, rtol=0, atol=1e-12)
