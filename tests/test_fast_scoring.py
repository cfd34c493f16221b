"""The compiled scorer gives the numpy path's learning curves, and stands aside where it must."""

from __future__ import annotations

import warnings
from typing import Any

import control
import numpy as np
import pytest

import lqrl
import lqrl.evaluation.batch as batch
from lqrl.errors import InvalidParameterError
from lqrl.evaluation.scoring import discounted_returns, horizon, learning_curve
from lqrl.learning.basis import RBFGrid, StateActionBasis
from lqrl.learning.config import LSPIConfig
from lqrl.learning.results import LearningResult
from lqrl.plants.linear import LinearPlant
from lqrl.policies.base import Policy
from lqrl.policies.greedy import GreedyQPolicy
from lqrl.policies.lqr_plus import LQRPlusRBFPolicy
from lqrl.policies.monotone import MonotoneRBFPolicy
from lqrl.problems.problem import Problem
from lqrl.problems.registry import get_problem

RTOL = 1e-12


def _result(problem: Problem, proto: Policy, params: np.ndarray) -> LearningResult:
    return LearningResult("test", np.arange(len(params), dtype=float), params, proto.grid,
                          np.asarray(problem.actions), problem.input_low, problem.input_high,
                          0, 0.0, 0, 0, LSPIConfig(sizes=proto.grid.sizes), proto)


def _random_result(problem: Problem, grid: RBFGrid, kind: str, count: int = 4,
                   seed: int = 0) -> LearningResult:
    """``count`` seeded random snapshots (the first all zeros, as a run's is)."""
    rng = np.random.default_rng(seed)
    proto: Policy
    if kind == "greedy":
        proto = GreedyQPolicy(StateActionBasis(grid, problem.actions),
                              np.zeros(problem.n_actions * grid.size),
                              problem.input_low, problem.input_high)
        params = rng.standard_normal((count, problem.n_actions, grid.size))
    else:
        span = float(np.max(problem.input_high - problem.input_low))
        zeros = np.zeros((problem.ninputs, grid.size))
        if kind == "lqr_plus":
            gain = lqrl.discounted_lqr(problem).L
            proto = LQRPlusRBFPolicy(grid, zeros, gain, problem.input_low, problem.input_high,
                                     problem.actions)
            span /= 4
        else:
            proto = MonotoneRBFPolicy(grid, zeros, problem.input_low, problem.input_high,
                                      problem.actions)
        params = rng.uniform(-span, span, (count, problem.ninputs, grid.size))
    params[0] = 0.0
    return _result(problem, proto, params)


def _general(problem: Problem, result: LearningResult, x0: np.ndarray | None = None,
             plant: Any = None, tol: float = 0.1) -> np.ndarray:
    """Scores by the numpy batch: every snapshot's stacked_inputs, step by step."""
    states = problem.eval_states if x0 is None else x0
    params = result.params
    x_init = np.broadcast_to(states, (params.shape[0], *states.shape))

    def act(x: np.ndarray) -> np.ndarray:
        return problem.saturate_input(result.prototype.stacked_inputs(params, x))

    return discounted_returns(problem, x_init, act, horizon(problem, tol), plant).mean(axis=1)


@pytest.fixture
def spy(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Counts the compiled scorer's answers (None counts too)."""
    calls: list[int] = []
    real = batch.compiled_returns

    def counting(*args: Any, **kwargs: Any) -> np.ndarray | None:
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(batch, "compiled_returns", counting)
    return calls


@pytest.mark.parametrize("kind", ["online", "monotone"])
def test_dc_motor_runs_score_to_the_same_bits(problem: Problem, online_run: LearningResult,
                                              monotone_run: LearningResult, kind: str,
                                              spy: list[int]) -> None:
    result = online_run if kind == "online" else monotone_run
    times, fast = learning_curve(problem, result)
    assert spy, "the DC motor's model must take the compiled path"
    np.testing.assert_array_equal(times, result.times)
    np.testing.assert_allclose(fast, _general(problem, result), rtol=RTOL, atol=0)
    # the same operations in the same order and numpy's exp: on this machine, the same bits
    if batch.exp_is_numpys():
        np.testing.assert_array_equal(fast, _general(problem, result))


@pytest.mark.parametrize("kind", ["greedy", "monotone", "lqr_plus"])
def test_random_snapshots_on_the_dc_motor(problem: Problem, kind: str, spy: list[int]) -> None:
    grid = RBFGrid(problem.state_low, problem.state_high, (9, 9))
    result = _random_result(problem, grid, kind, count=5)
    fast = learning_curve(problem, result)[1]
    assert spy
    np.testing.assert_allclose(fast, _general(problem, result), rtol=RTOL, atol=0)
    assert len(np.unique(fast)) > 2        # the snapshots differ, so do their scores


@pytest.mark.parametrize("kind", ["greedy", "monotone"])
def test_cart_pole_four_states(kind: str, spy: list[int]) -> None:
    cp = get_problem("cart_pole")
    grid = RBFGrid(cp.state_low, cp.state_high, (5, 5, 5, 5))
    result = _random_result(cp, grid, kind, count=3, seed=1)
    fast = learning_curve(cp, result)[1]
    assert spy
    np.testing.assert_allclose(fast, _general(cp, result), rtol=RTOL, atol=0)


def _linear_pendulum() -> Problem:
    """The pendulum's linear model with its angle wrapped (no plant factory)."""
    p = get_problem("pendulum_swingup")
    return Problem(p.system, p.Q, p.R, p.gamma, p.state_low, p.state_high, p.input_low,
                   p.input_high, p.actions, eval_states=p.eval_states, name="pendulum_linear",
                   periodic=p.periodic)


@pytest.mark.parametrize("kind", ["greedy", "monotone"])
def test_periodic_states_wrap_as_the_problem_plant_does(kind: str, spy: list[int]) -> None:
    pend = _linear_pendulum()
    assert not pend.plant_is_model and pend.plant_factory is None
    grid = RBFGrid(pend.state_low, pend.state_high, (11, 11), periodic=(True, False))
    result = _random_result(pend, grid, kind, count=3, seed=2)
    fast = learning_curve(pend, result)[1]
    assert spy
    plant = pend.plant()                       # wraps the angle, batch-steps: the numpy path
    try:
        slow = _general(pend, result, plant=plant)
    finally:
        plant.close()
    np.testing.assert_allclose(fast, slow, rtol=RTOL, atol=0)


def test_a_linear_plant_given_is_scored_by_its_compiled_dynamics(problem: Problem,
                                                                   spy: list[int]) -> None:
    plant = problem.plant()                    # a LinearPlant: SupportsCompiledSteps
    grid = RBFGrid(problem.state_low, problem.state_high, (9, 9))
    result = _random_result(problem, grid, "monotone", count=3, seed=3)
    fast = learning_curve(problem, result, plant=plant)[1]
    assert spy
    # the per-state path: each snapshot on the plant, state after state
    slow = np.array([lqrl.score(problem, result.policy(i), plant=plant)
                     for i in range(len(result.times))])
    np.testing.assert_allclose(fast, slow, rtol=RTOL, atol=0)


class _BareLinear:
    """The DC motor model as a plant with batch steps and no compiled capability."""

    def __init__(self, problem: Problem) -> None:
        self._p = problem
        self.dt = problem.dt

    def batch_step(self, x: np.ndarray, u: np.ndarray, t: float = 0.0) -> np.ndarray:
        return self._p.saturate_state(x @ self._p.A.T + u @ self._p.B.T)

    def reset(self, x0: np.ndarray) -> np.ndarray:
        raise AssertionError("a batch-stepping plant is not reset")

    def step(self, u: np.ndarray) -> np.ndarray:
        raise AssertionError("a batch-stepping plant is not stepped")

    def close(self) -> None:
        pass


def test_plants_without_the_capability_take_the_general_path(problem: Problem,
                                                             spy: list[int]) -> None:
    grid = RBFGrid(problem.state_low, problem.state_high, (9, 9))
    result = _random_result(problem, grid, "greedy", count=3, seed=4)
    got = learning_curve(problem, result, plant=_BareLinear(problem))[1]
    assert not spy
    np.testing.assert_allclose(got, learning_curve(problem, result)[1], rtol=RTOL, atol=0)


def test_a_nonlinear_problem_takes_the_general_path(spy: list[int]) -> None:
    pend = get_problem("pendulum_swingup")
    grid = RBFGrid(pend.state_low, pend.state_high, (5, 5), periodic=(True, False))
    result = _random_result(pend, grid, "monotone", count=2, seed=5)
    x0 = pend.eval_states[:3]
    got = learning_curve(pend, result, x0=x0, tol=10.0)[1]
    assert not spy
    plant = pend.plant()
    try:
        want = _general(pend, result, x0=x0, plant=plant, tol=10.0)
    finally:
        plant.close()
    np.testing.assert_array_equal(got, want)


def _zero_away(starts: np.ndarray) -> type[MonotoneRBFPolicy]:
    """A monotone policy class whose inputs are its parent's at ``starts`` and 0 elsewhere
    (the first step from ``starts`` is the parent's, every later one is not)."""

    class ZeroAway(MonotoneRBFPolicy):
        def stacked_inputs(self, params: np.ndarray, x: np.ndarray) -> np.ndarray:
            at = (x[..., None, :] == starts).all(axis=-1).any(axis=-1)
            return np.where(at[..., None], super().stacked_inputs(params, x), 0.0)

        def with_parameters(self, params: np.ndarray) -> MonotoneRBFPolicy:
            return ZeroAway(self.grid, params, self.input_low, self.input_high, self.actions)

    return ZeroAway


def test_a_subclass_changing_the_inputs_is_not_scored_by_its_parents_compiled_form(
        problem: Problem) -> None:
    grid = RBFGrid(problem.state_low, problem.state_high, (9, 9))
    base = _random_result(problem, grid, "monotone", count=3, seed=8)
    proto = _zero_away(problem.eval_states)(grid, base.params[0], problem.input_low,
                                            problem.input_high, problem.actions)
    assert proto.compiled() is None
    result = _result(problem, proto, base.params)
    got = learning_curve(problem, result)[1]
    want = _general(problem, result)
    np.testing.assert_array_equal(got, want)
    # the parent's compiled form agrees on the first step from X0, then goes its own way
    parent = batch.compiled_returns(problem, base.prototype, base.params, problem.actions,
                                    problem.eval_states, horizon(problem), _model(problem))
    assert parent is not None
    parent_scores = parent.mean(axis=1)
    assert parent_scores[0] == want[0]          # zero parameters: zero inputs either way
    assert np.all(np.abs(parent_scores[1:] - want[1:]) > 1.0)


class _Contrary(MonotoneRBFPolicy):
    """A policy whose inputs are not what the compiled form it declares computes."""

    def stacked_inputs(self, params: np.ndarray, x: np.ndarray) -> np.ndarray:
        return -super().stacked_inputs(params, x)

    def with_parameters(self, params: np.ndarray) -> _Contrary:
        return _Contrary(self.grid, params, self.input_low, self.input_high, self.actions)

    def _compile(self) -> Any:
        return MonotoneRBFPolicy._compile(self)


def test_a_policy_its_compiled_form_does_not_reproduce_is_scored_by_numpy(
        problem: Problem, spy: list[int]) -> None:
    grid = RBFGrid(problem.state_low, problem.state_high, (9, 9))
    base = _random_result(problem, grid, "monotone", count=3, seed=6)
    proto = _Contrary(grid, base.params[0], problem.input_low, problem.input_high,
                      problem.actions)
    assert proto.compiled() is not None         # it declares one: the scorer checks it
    result = _result(problem, proto, base.params)
    with pytest.warns(RuntimeWarning, match=r"test_fast_scoring\._Contrary"):
        got = learning_curve(problem, result)[1]
    assert spy                                  # asked, and it declined
    np.testing.assert_array_equal(got, _general(problem, result))
    assert not np.allclose(got, learning_curve(problem, base)[1])


def test_a_policy_without_a_compiled_form_is_scored_by_numpy(problem: Problem) -> None:
    grid = RBFGrid(problem.state_low, problem.state_high, (9, 9))
    base = _random_result(problem, grid, "monotone", count=2, seed=7)
    proto = MonotoneRBFPolicy(grid, base.params[0], problem.input_low, problem.input_high)
    assert proto.compiled() is None
    result = _result(problem, proto, base.params)
    assert batch.compiled_returns(problem, proto, base.params, problem.actions,
                                  problem.eval_states, 3, _model(problem)) is None
    np.testing.assert_array_equal(learning_curve(problem, result)[1], _general(problem, result))


def _model(problem: Problem) -> lqrl.plants.capabilities.LinearDynamics:
    from lqrl.plants.capabilities import LinearDynamics

    return LinearDynamics(problem.A, problem.B, problem.state_low, problem.state_high)


def _two_inputs(problem: Problem) -> Problem:
    """The DC motor's model with a second, weaker input acting on both states."""
    B = np.hstack([problem.B, [[0.001], [-0.3]]])
    system = control.ss(problem.A, B, np.eye(2), np.zeros((2, 2)), problem.dt)
    return Problem(system, problem.Q, np.diag([0.01, 0.02]), problem.gamma,
                   problem.state_low, problem.state_high, [-10.0, -5.0], [10.0, 5.0],
                   [[-10.0, 0.0, 10.0], [-5.0, 5.0]], eval_states=problem.eval_states,
                   name="dc_motor_two_inputs")


@pytest.mark.parametrize("kind", ["greedy", "monotone", "lqr_plus"])
def test_two_inputs(problem: Problem, kind: str, spy: list[int]) -> None:
    two = _two_inputs(problem)
    assert two.ninputs == 2 and two.n_actions == 6
    grid = RBFGrid(two.state_low, two.state_high, (7, 9))
    result = _random_result(two, grid, kind, count=4, seed=9)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)   # the compiled form is not declined
        fast = learning_curve(two, result)[1]
    assert spy
    direct = batch.compiled_returns(two, result.prototype, result.params, two.actions,
                                    two.eval_states, horizon(two), _model(two))
    assert direct is not None
    np.testing.assert_array_equal(fast, direct.mean(axis=1))
    np.testing.assert_allclose(fast, _general(two, result), rtol=RTOL, atol=0)
    assert len(np.unique(fast)) > 2


def test_a_grid_axis_longer_than_max_axis_takes_the_numpy_path(problem: Problem,
                                                               spy: list[int]) -> None:
    grid = RBFGrid(problem.state_low, problem.state_high, (batch.MAX_AXIS + 1, 3))
    result = _random_result(problem, grid, "greedy", count=2, seed=10)
    assert batch.compiled_returns(problem, result.prototype, result.params, problem.actions,
                                  problem.eval_states, 3, _model(problem)) is None
    got = learning_curve(problem, result)[1]
    assert spy                                  # asked, and it declined
    np.testing.assert_array_equal(got, _general(problem, result))


def test_initial_states_outside_the_plants_state_box_take_the_general_path(
        problem: Problem, spy: list[int]) -> None:
    half_low, half_high = problem.state_low / 2, problem.state_high / 2
    plant = LinearPlant(problem.system, half_low, half_high, problem.input_low,
                                    problem.input_high)
    grid = RBFGrid(problem.state_low, problem.state_high, (9, 9))
    result = _random_result(problem, grid, "monotone", count=2, seed=11)
    inside = np.all((problem.eval_states >= half_low) & (problem.eval_states <= half_high),
                    axis=1)
    assert inside.any() and not inside.all()
    # inside the plant's box: its compiled dynamics
    x0 = problem.eval_states[inside]
    fast = learning_curve(problem, result, x0=x0, plant=plant)[1]
    assert spy
    slow = np.array([lqrl.score(problem, result.policy(i), x0=x0, plant=plant)
                     for i in range(len(result.times))])
    np.testing.assert_allclose(fast, slow, rtol=RTOL, atol=0)
    # a state outside it: the general path, where the plant's reset refuses it
    spy.clear()
    with pytest.raises(InvalidParameterError, match="x0"):
        learning_curve(problem, result, plant=plant)
    assert not spy
