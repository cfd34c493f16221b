"""Algorithm 1 (online LSPI) and Algorithm 2 (online LSPI with monotone policies).

The reference points are computed, not copied: the zero policy (≈ −500 on X0)
and the saturated discounted LQR policy (≈ −226.8, near-optimal for this
problem) bracket what a learner can reach.
"""

from __future__ import annotations

import numpy as np
import pytest

import lqrl
from lqrl import (
    LinearPlant,
    LSPIConfig,
    MonotoneOnlineLSPI,
    OnlineLSPI,
    learning_curve,
)
from lqrl.learning.basis import RBFGrid, StateActionBasis
from lqrl.learning.loop import LearningResult, exploration_schedule


class RecordingPlant:
    """A LinearPlant that records every reset state and applied input."""

    def __init__(self, problem: lqrl.Problem) -> None:
        self._plant: LinearPlant = problem.plant()
        self.resets: list[np.ndarray] = []
        self.inputs: list[np.ndarray] = []
        self.states: list[np.ndarray] = []
        self.closed = False

    @property
    def dt(self) -> float:
        return self._plant.dt

    @property
    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self._plant.state_bounds

    @property
    def input_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self._plant.input_bounds

    def reset(self, x0: np.ndarray) -> np.ndarray:
        self.resets.append(np.array(x0, dtype=float))
        x = self._plant.reset(x0)
        self.states.append(x.copy())
        return x

    def step(self, u: np.ndarray) -> np.ndarray:
        self.inputs.append(np.array(u, dtype=float))
        x = self._plant.step(u)
        self.states.append(x.copy())
        return x

    def close(self) -> None:
        self.closed = True


def _final_score(problem: lqrl.Problem, run: LearningResult) -> float:
    return float(learning_curve(problem, run)[1][-1])


# -- short runs beat the zero policy -------------------------------------------------------------

def test_online_short_run_beats_zero_and_initial_policy(problem: lqrl.Problem,
                                                        online_run: LearningResult,
                                                        zero_score: float,
                                                        lqr_score: float) -> None:
    _, scores = learning_curve(problem, online_run)
    # More than half-way from the zero policy to the saturated LQR policy ...
    assert scores[-1] > zero_score + 0.5 * (lqr_score - zero_score)
    # ... better than the initial policy (u = −10 everywhere) ...
    assert scores[-1] > scores[0]
    # ... and not better than near-optimal by more than the truncation error allows.
    assert scores[-1] < lqr_score + 2.0


def test_monotone_short_run_beats_zero_and_online(problem: lqrl.Problem,
                                                  monotone_run: LearningResult,
                                                  online_run: LearningResult, zero_score: float,
                                                  lqr_score: float) -> None:
    _, scores = learning_curve(problem, monotone_run)
    assert scores[0] == pytest.approx(zero_score)          # initial policy u = 0
    assert scores[-1] > zero_score + 0.5 * (lqr_score - zero_score)
    # The paper converges in about 50 s; after 30 s it is within 5 % of saturated LQR ...
    assert scores[-1] > 1.05 * lqr_score
    assert scores[-1] < lqr_score + 2.0
    # ... and ahead of the original online LSPI after the same interaction time (Fig. 1).
    assert scores[-1] > _final_score(problem, online_run)


# -- initial policies ----------------------------------------------------------------------------

def test_online_initial_snapshot_applies_first_action(problem: lqrl.Problem,
                                                      online_run: LearningResult) -> None:
    np.testing.assert_array_equal(online_run.params[0], 0.0)
    x = np.random.default_rng(0).uniform(problem.state_low, problem.state_high, (200, 2))
    np.testing.assert_array_equal(online_run.policy(0)(x), np.full((200, 1), -10.0))


def test_monotone_initial_policy_is_zero(problem: lqrl.Problem,
                                         monotone_run: LearningResult) -> None:
    np.testing.assert_array_equal(monotone_run.params[0], 0.0)
    x = np.random.default_rng(0).uniform(problem.state_low, problem.state_high, (200, 2))
    np.testing.assert_array_equal(monotone_run.policy(0)(x), np.zeros((200, 1)))


@pytest.mark.parametrize(("cls", "first_input"), [(OnlineLSPI, -10.0),
                                                  (MonotoneOnlineLSPI, 0.0)])
def test_without_exploration_the_initial_policy_acts(problem: lqrl.Problem, cls: type,
                                                     first_input: float) -> None:
    """Until the first improvement (after K_θ + 1 transitions) the initial policy acts."""
    cfg = LSPIConfig(epsilon0=0.0, epsilon_final=0.0, n_samples=81)
    plant = RecordingPlant(problem)
    result = cls(problem, cfg, plant=plant).learn(1.5, seed=3)
    inputs = np.array(plant.inputs)
    assert inputs.shape == (300, 1)
    np.testing.assert_array_equal(inputs[:101], first_input)
    assert result.n_improvements == (300 - 1) // 100
    assert not plant.closed  # a plant handed in is the caller's to close


def test_algorithm1_first_improvements_equal_eq6_replayed(problem: lqrl.Problem) -> None:
    """Replay lines 6-10 of Algorithm 1 on the recorded transitions, one at a time.

    Transition ``k`` updates Γ and z with the greedy action of the policy in
    force at ``k`` (θ_ℓ) at ``x_{k+1}``; θ_{ℓ+1} = Γ⁻¹ z at k = (ℓ + 1) K_θ.
    Snapshots every sample expose θ after each step.
    """
    cfg = LSPIConfig(snapshot_interval=problem.dt)
    plant = RecordingPlant(problem)
    run = OnlineLSPI(problem, cfg, plant=plant).learn(1.5, seed=10)
    assert len(plant.resets) == 1
    xs, us = np.array(plant.states), np.array(plant.inputs)
    basis = StateActionBasis(RBFGrid(problem.state_low, problem.state_high, (9, 9)),
                             problem.actions)
    a = np.array([int(np.flatnonzero(problem.actions[:, 0] == u[0])[0]) for u in us])
    Gamma, z = 1e-3 * np.eye(243), np.zeros(243)
    theta = np.zeros(243)
    for k in range(300):
        x, x_next = xs[k], xs[k + 1]
        r = -(x @ problem.Q @ x) - (us[k] @ problem.R @ us[k])
        a_next = int(np.argmax([basis(x_next, j) @ theta for j in range(3)]))
        f = basis(x, int(a[k]))
        Gamma += np.outer(f, f - problem.gamma * basis(x_next, a_next))
        z += f * r
        if k and k % 100 == 0:
            theta = np.linalg.solve(Gamma, z)
        np.testing.assert_allclose(run.params[k + 1].ravel(), theta, rtol=1e-6,
                                   atol=1e-6 * max(1.0, float(np.abs(theta).max())))
    assert run.n_improvements == 2 and np.any(theta != 0)


# -- interaction loop ----------------------------------------------------------------------------

def test_trials_start_from_uniform_random_states(problem: lqrl.Problem) -> None:
    plant = RecordingPlant(problem)
    cfg = LSPIConfig(n_samples=81)
    MonotoneOnlineLSPI(problem, cfg, plant=plant).learn(30.0, seed=4)
    resets = np.array(plant.resets)
    assert resets.shape == (20, 2)                         # 30 s / 1.5-s trials
    assert len(plant.inputs) == 6000
    lo, hi = problem.state_low, problem.state_high
    assert np.all((resets >= lo) & (resets <= hi))
    # Uniform: every half of each state range gets at least one of 20 starts
    # (probability of failure 2 · 2 · 2^-20 < 4e-6 for a uniform sampler).
    mid = (lo + hi) / 2
    assert np.all((resets < mid).any(axis=0)) and np.all((resets > mid).any(axis=0))
    # Algorithm 2, lines 5 and 7: while learning, only the discrete actions are applied.
    assert set(np.unique(np.array(plant.inputs))) <= {-10.0, 0.0, 10.0}


def test_monotone_policy_is_continuous_in_evaluation(problem: lqrl.Problem,
                                                     monotone_run: LearningResult) -> None:
    x = np.random.default_rng(1).uniform(problem.state_low, problem.state_high, (500, 2))
    u = monotone_run.policy(-1)(x)
    assert np.all(np.abs(u) <= 10.0)
    assert np.mean(~np.isin(u, [-10.0, 0.0, 10.0])) > 0.1   # not quantized


def test_full_exploration_draws_actions_uniformly(problem: lqrl.Problem) -> None:
    cfg = LSPIConfig(epsilon0=1.0, epsilon_final=1.0)
    plant = RecordingPlant(problem)
    OnlineLSPI(problem, cfg, plant=plant).learn(3.0, seed=5)
    counts = np.array([np.sum(np.array(plant.inputs)[:, 0] == a) for a in (-10, 0, 10)])
    assert counts.sum() == 600
    # Binomial(600, 1/3): mean 200, sd 11.5; bounds at more than 4 sd.
    assert np.all((counts > 150) & (counts < 250))


def test_exploration_schedule_reaches_01_at_200s() -> None:
    cfg = LSPIConfig()
    eps0, rho = exploration_schedule(cfg, 0.005)
    assert eps0 == 1.0
    assert 0 < rho < 1
    assert eps0 * rho ** round(200 / 0.005) == pytest.approx(0.1, rel=1e-9)
    assert eps0 * rho ** round(100 / 0.005) == pytest.approx(np.sqrt(0.1), rel=1e-9)
    other = LSPIConfig(epsilon0=0.5, epsilon_final=0.05, epsilon_final_time=10.0)
    e, r = exploration_schedule(other, 0.01)
    assert e * r**1000 == pytest.approx(0.05, rel=1e-9)


def test_snapshots_every_5_s(online_run: LearningResult, monotone_run: LearningResult) -> None:
    for run, p in ((online_run, 3), (monotone_run, 1)):
        duration = run.n_steps * 0.005
        np.testing.assert_allclose(run.times, np.arange(0, duration + 1e-9, 5.0))
        assert run.params.shape == (run.times.size, p, 81)
        assert run.n_improvements == (run.n_steps - 1) // 100
        assert run.config == LSPIConfig()


def test_custom_snapshot_interval(problem: lqrl.Problem) -> None:
    run = OnlineLSPI(problem, LSPIConfig(snapshot_interval=0.5)).learn(3.0, seed=0)
    np.testing.assert_allclose(run.times, np.arange(0, 3.0 + 1e-9, 0.5))


def test_every_monotone_snapshot_satisfies_constraints(monotone_run: LearningResult) -> None:
    C = lqrl.policies.monotonicity_constraints((9, 9), monotone_run.delta_mon)
    np.testing.assert_array_equal(monotone_run.delta_mon, [[-1, -1]])
    for params in monotone_run.params:
        tol = 1e-8 * max(1.0, float(np.abs(params).max()))
        assert np.max(C @ params.ravel()) <= tol
    assert np.any(monotone_run.params[-1] != 0)


def test_monotone_qp_figures(monotone_run: LearningResult) -> None:
    qp = monotone_run.qp
    assert qp["count"] == monotone_run.n_improvements == len(monotone_run.qp_solve_ms)
    assert qp["failures"] == 0
    assert 0 < qp["median_ms"] <= qp["p99_ms"] <= qp["max_ms"]
    assert qp["max_ms"] == pytest.approx(float(np.max(monotone_run.qp_solve_ms)))


def test_user_delta_mon_is_respected(problem: lqrl.Problem) -> None:
    run = MonotoneOnlineLSPI(problem, LSPIConfig(sizes=(5, 4), n_samples=100),
                             delta_mon=[[0, -1]]).learn(3.0, seed=6)
    C = lqrl.policies.monotonicity_constraints((5, 4), [[0, -1]])
    assert C.shape[0] == 5 * 3
    for params in run.params:
        assert np.max(C @ params.ravel()) <= 1e-8 * max(1.0, float(np.abs(params).max()))
    np.testing.assert_array_equal(run.delta_mon, [[0, -1]])


# -- reproducibility -----------------------------------------------------------------------------

@pytest.mark.parametrize("cls", [OnlineLSPI, MonotoneOnlineLSPI])
def test_same_seed_same_run_other_seed_other_run(problem: lqrl.Problem, cls: type) -> None:
    a = cls(problem).learn(10.0, seed=7)
    b = cls(problem).learn(10.0, seed=7)
    c = cls(problem).learn(10.0, seed=8)
    np.testing.assert_array_equal(a.params, b.params)
    np.testing.assert_array_equal(a.times, b.times)
    np.testing.assert_array_equal(learning_curve(problem, a)[1], learning_curve(problem, b)[1])
    assert a.seed == 7
    assert not np.array_equal(a.params[-1], c.params[-1])
    assert not np.array_equal(learning_curve(problem, a)[1], learning_curve(problem, c)[1])


def test_generator_seed_is_used(problem: lqrl.Problem) -> None:
    a = OnlineLSPI(problem).learn(3.0, seed=np.random.default_rng(9))
    b = OnlineLSPI(problem).learn(3.0, seed=np.random.default_rng(9))
    np.testing.assert_array_equal(a.params, b.params)
    assert a.seed is None


def test_final_policy_is_a_snapshot_whatever_the_duration(problem: lqrl.Problem) -> None:
    # 7 s is not a multiple of the 5-s snapshot interval: the policy after the last
    # improvements (k = 1100 ... 1300) must still be the last snapshot
    res = OnlineLSPI(problem).learn(7.0, seed=0)
    np.testing.assert_allclose(res.times, [0.0, 5.0, 7.0])
    assert not np.array_equal(res.params[-1], res.params[-2])
    assert res.n_improvements == (1400 - 1) // 100


def test_numpy_probability_is_accepted() -> None:
    assert LSPIConfig(epsilon0=np.float32(0.5)).epsilon0 == 0.5
