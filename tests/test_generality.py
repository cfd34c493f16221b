"""Beyond the DC motor: other dimensions, several inputs, regional monotonicity,
memory checks, and plant failures that keep the run's data."""

from __future__ import annotations

import control
import numpy as np
import pytest

import lqrl
from lqrl.learning.monotone_fit import MonotonePolicyFit


def _zero_score(problem: lqrl.Problem) -> float:
    return lqrl.score(problem, lambda x: np.zeros((len(x), problem.ninputs)))


def _first_order() -> lqrl.Problem:
    """D = 1: an unstable first-order plant x' = 1.02 x + 0.05 u (dt = 0.01 s)."""
    sys = control.ss([[1.02]], [[0.05]], [[1.0]], [[0.0]], dt=0.01)
    return lqrl.Problem(sys, Q=[[1.0]], R=[[0.01]], gamma=0.95, state_low=[-2.0],
                        state_high=[2.0], input_low=[-2.0], input_high=[2.0],
                        actions=[-2.0, 0.0, 2.0], eval_states=[[-1.5], [-0.5], [0.5], [1.5]])


def _triple() -> lqrl.Problem:
    """D = 3: an unstable lag driving two stable lags (dt = 0.05 s)."""
    a = np.array([[0.5, 0.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, -1.0]])
    b = np.array([[1.0], [0.0], [0.0]])
    sys = control.c2d(control.ss(a, b, np.eye(3), np.zeros((3, 1))), 0.05)
    return lqrl.Problem(sys, Q=np.eye(3), R=[[0.1]], gamma=0.95, state_low=[-1.0] * 3,
                        state_high=[1.0] * 3, input_low=[-1.0], input_high=[1.0],
                        actions=[-1.0, 0.0, 1.0])


def _two_motors() -> lqrl.Problem:
    """m = 2: two DC motors side by side (block-diagonal), per-input action levels."""
    one = lqrl.problems.dc_motor.dc_motor_system()
    a = np.kron(np.eye(2), np.asarray(one.A))
    b = np.kron(np.eye(2), np.asarray(one.B))
    sys = control.ss(a, b, np.eye(4), np.zeros((4, 2)), dt=one.dt)
    hi = np.array([np.pi, 16 * np.pi] * 2)
    return lqrl.Problem(sys, Q=np.diag([5.0, 0.01] * 2), R=0.01 * np.eye(2), gamma=0.95,
                        state_low=-hi, state_high=hi, input_low=[-10.0, -10.0],
                        input_high=[10.0, 10.0], actions=[[-10.0, 0.0, 10.0]] * 2,
                        eval_states=[[1.0, 0.0, -1.0, 0.0], [-2.0, 5.0, 0.5, -5.0],
                                     [0.0, 20.0, 2.0, 0.0]])


@pytest.mark.parametrize("make", [_first_order, _triple], ids=["D1", "D3"])
@pytest.mark.parametrize("algorithm", [lqrl.MonotoneOnlineLSPI, lqrl.OnlineLSPI])
def test_other_dimensions_learn(make: type, algorithm: type) -> None:
    problem = make()
    sizes, duration = ((9,), 20.0) if problem.nstates == 1 else ((5, 5, 5), 100.0)
    cfg = lqrl.LSPIConfig(sizes=sizes, n_samples=400, epsilon_final_time=duration / 2)
    learner = algorithm(problem, cfg)
    res = learner.learn(duration, seed=0)
    assert res.params.shape[-1] == int(np.prod(sizes))
    scores = lqrl.learning_curve(problem, res)[1]
    zero = _zero_score(problem)
    lqr = lqrl.score(problem, lambda x: lqrl.discounted_lqr(problem).policy(x, problem))
    assert lqr > zero                                  # there is something to learn
    assert scores[-1] > zero + 0.5 * (lqr - zero), (zero, lqr, scores[-1])
    if algorithm is lqrl.MonotoneOnlineLSPI:
        C = lqrl.policies.monotonicity_constraints(sizes, res.delta_mon)
        assert all(np.all(C @ p.ravel() <= 1e-7) for p in res.params)


def test_two_inputs_one_parameter_vector_and_direction_each() -> None:
    problem = _two_motors()
    assert problem.n_actions == 9                      # product of per-input levels
    design = lqrl.discounted_lqr(problem)
    # decoupled motors: each input sees only its own motor's states
    np.testing.assert_array_equal(design.delta_mon, [[-1, -1, 0, 0], [0, 0, -1, -1]])
    cfg = lqrl.LSPIConfig(sizes=(3, 3, 3, 3), n_samples=400)
    with pytest.warns(lqrl.MonotonicityWarning):
        learner = lqrl.MonotoneOnlineLSPI(problem, cfg)
    res = learner.learn(30.0, seed=1)
    assert res.params.shape[1:] == (2, 81)
    C = lqrl.policies.monotonicity_constraints(cfg.sizes, res.delta_mon)
    assert C.shape[0] == lqrl.policies.constraint_count(cfg.sizes, res.delta_mon) == 2 * 2 * 54
    assert all(np.all(C @ p.ravel() <= 1e-7) for p in res.params)
    u = res.policy()(problem.eval_states)
    assert u.shape == (3, 2)
    assert lqrl.learning_curve(problem, res)[1][-1] > _zero_score(problem)


def test_a_configuration_that_does_not_fit_is_refused_with_the_estimate() -> None:
    problem = lqrl.dc_motor_problem()
    learner = lqrl.OnlineLSPI(problem, lqrl.LSPIConfig(sizes=(400, 400)))
    size = learner.run_size()
    assert size.n_q_basis == 3 * 160_000
    assert size.bytes >= 8 * size.n_q_basis**2        # Γ alone
    with pytest.raises(lqrl.InvalidParameterError, match=r"config.sizes: .*GiB.*available"):
        learner.learn(2.0)
    small = lqrl.MonotoneOnlineLSPI(problem).run_size()
    assert (small.n_state_rbfs, small.n_q_basis, small.n_policy_params) == (81, 243, 81)
    assert "243 Q-function basis functions" in small.describe()


@pytest.mark.parametrize(("low", "high"), [([-1.0, -20.0], [2.0, 30.0]),
                                           ([0.0, 0.0], [np.pi, 16 * np.pi])])
def test_regional_constraint_count_is_the_formula_on_the_sub_grid(low: list, high: list) -> None:
    grid = lqrl.learning.basis.RBFGrid([-np.pi, -16 * np.pi], [np.pi, 16 * np.pi], (9, 9))
    mask = lqrl.policies.region_mask(grid, low, high)
    m1 = int(np.sum((grid.centers_1d[0] >= low[0]) & (grid.centers_1d[0] <= high[0])))
    m2 = int(np.sum((grid.centers_1d[1] >= low[1]) & (grid.centers_1d[1] <= high[1])))
    for delta in ([[-1, -1]], [[1, 0]], [[0, -1]]):
        C = lqrl.policies.monotonicity_constraints((9, 9), delta, mask)
        want = (delta[0][0] != 0) * (m1 - 1) * m2 + (delta[0][1] != 0) * (m2 - 1) * m1
        count = lqrl.policies.constraint_count((9, 9), delta, (low, high), grid)
        assert C.shape[0] == want == count
        # every constrained pair lies inside the region
        touched = np.unique(C.indices)
        assert mask.ravel()[touched].all()


def test_regional_monotonicity_holds_inside_the_region_only() -> None:
    grid = lqrl.learning.basis.RBFGrid([0.0, 0.0], [1.0, 1.0], (13, 13))
    rng = np.random.default_rng(0)
    samples = rng.uniform(0.0, 1.0, (2000, 2))
    # increasing targets everywhere: the opposite of the imposed decreasing order
    targets = np.clip(20 * (samples[:, :1] + samples[:, 1:]) - 20 + rng.normal(0, 2, (2000, 1)),
                      -10, 10)
    low, high = np.array([0.4, 0.3]), np.array([0.7, 0.6])
    fit = MonotonePolicyFit(grid, [[-1, -1]], samples,
                            inside=lqrl.policies.region_mask(grid, low, high, margin=3.0))
    params, ok = fit.fit(targets, np.zeros((1, grid.size)))
    assert ok
    policy = lqrl.MonotoneRBFPolicy(grid, params, [-1e9], [1e9])
    s = np.linspace(0.0, 1.0, 201)

    def worst_increase(lo: np.ndarray, hi: np.ndarray) -> float:
        xs, ys = np.meshgrid(s[(s >= lo[0]) & (s <= hi[0])], s[(s >= lo[1]) & (s <= hi[1])],
                             indexing="ij")
        u = policy.raw(np.c_[xs.ravel(), ys.ravel()])[:, 0].reshape(xs.shape)
        return max(np.diff(u, axis=0).max(), np.diff(u, axis=1).max())

    assert worst_increase(low, high) <= 1e-4          # decreasing inside the region
    assert worst_increase(np.zeros(2), np.ones(2)) > 0.5   # and free (increasing) outside


class _NaNPlant:
    """The DC motor whose state turns non-finite at a given step."""

    def __init__(self, problem: lqrl.Problem, bad_step: int) -> None:
        self._inner, self._bad, self._k = problem.plant(), bad_step, 0
        self.dt, self.state_bounds = self._inner.dt, self._inner.state_bounds
        self.input_bounds = self._inner.input_bounds

    def reset(self, x0: np.ndarray) -> np.ndarray:
        return self._inner.reset(x0)

    def step(self, u: np.ndarray) -> np.ndarray:
        x = self._inner.step(u)
        self._k += 1
        return np.array([np.nan, x[1]]) if self._k - 1 == self._bad else x

    def close(self) -> None:
        pass


@pytest.mark.parametrize("asynchronous", [False, True])
def test_a_non_finite_plant_state_stops_the_run_and_keeps_its_data(asynchronous: bool) -> None:
    problem = lqrl.dc_motor_problem()
    with pytest.raises(lqrl.PlantError, match=r"non-finite state \[nan, .*\] at step 1234") as e:
        lqrl.OnlineLSPI(problem, plant=_NaNPlant(problem, 1234)).learn(
            20.0, seed=0, asynchronous=asynchronous)
    partial = e.value.partial_result
    assert partial.times[0] == 0.0 and partial.times[-1] <= 1234 * problem.dt
    assert partial.n_improvements >= 1 if not asynchronous else partial.n_steps >= 1200
    assert len(partial.times) == partial.params.shape[0] >= 2
