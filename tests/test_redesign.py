"""LQR redesign from transitions, the guard, and the guarded LQR-seeded run."""

from __future__ import annotations

import control
import numpy as np
import pytest

import lqrl
from lqrl.control.identify import identify, redesign_lqr
from lqrl.evaluation.guard import guard
from lqrl.plants import LinearPlant
from lqrl.problems.dc_motor import DCMotorParameters, dc_motor_problem, dc_motor_system
from lqrl.problems.mismatch import mismatched_motor
from lqrl.redesign import LQRRedesign, RedesignConfig, collect_transitions
from lqrl.training import TrainConfig, run_experiment


def _random_problem(rng: np.random.Generator, n: int = 3, m: int = 2) -> lqrl.Problem:
    A = np.eye(n) + 0.05 * rng.standard_normal((n, n))
    B = rng.standard_normal((n, m))
    return lqrl.Problem(system=control.ss(A, B, np.eye(n), np.zeros((n, m)), 0.01),
                        Q=np.eye(n), R=np.eye(m), gamma=0.95, state_low=-np.ones(n),
                        state_high=np.ones(n), input_low=-np.ones(m), input_high=np.ones(m),
                        actions=[[-1, 0, 1]] * m)


def _saturated_lqr(problem: lqrl.Problem, gain: np.ndarray):
    return lambda x: problem.saturate_input(np.atleast_2d(x) @ gain.T)


def test_identify_recovers_a_linear_model_to_rounding() -> None:
    rng = np.random.default_rng(1)
    prob = _random_problem(rng)
    x = rng.uniform(-0.5, 0.5, size=(200, 3))
    u = rng.uniform(-1, 1, size=(200, 2))
    c = np.array([0.01, -0.02, 0.005])
    model = identify(prob, x, u, x @ prob.A.T + u @ prob.B.T)
    np.testing.assert_allclose(model.A, prob.A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.B, prob.B, rtol=0, atol=1e-12)
    assert model.n_used == 200 and model.residual_rms.max() < 1e-12
    shifted = identify(prob, x, u, x @ prob.A.T + u @ prob.B.T + c, affine=True)
    np.testing.assert_allclose(shifted.c, c, rtol=0, atol=1e-12)
    np.testing.assert_allclose(shifted.A, prob.A, rtol=0, atol=1e-12)


def test_identify_recovers_coulomb_friction_in_input_units(problem: lqrl.Problem) -> None:
    from lqrl.control.identify import friction_compensation
    from lqrl.learning.basis import RBFGrid

    rng = np.random.default_rng(5)
    x = rng.uniform(-1, 1, size=(300, 2)) * np.array([3.0, 40.0])
    u = rng.uniform(-10, 10, size=(300, 1))
    level = 0.9
    xn = x @ problem.A.T + (u - level * np.sign(x[:, [1]])) @ problem.B.T
    model = identify(problem, x, u, xn, coulomb=1)
    np.testing.assert_allclose(model.coulomb, [level], rtol=1e-9)
    np.testing.assert_allclose(model.A, problem.A, rtol=0, atol=1e-10)
    np.testing.assert_allclose(model.predict(x, u), xn, rtol=0, atol=1e-9)
    grid = RBFGrid(problem.state_low, problem.state_high, (9, 9))
    samples = rng.uniform(problem.state_low, problem.state_high, size=(2000, 2))
    comp = grid(samples) @ friction_compensation(model, grid, samples).T
    # the smooth fit of the step f sign(v): its sign and, on average, its level away
    # from zero speed (farther than two RBF widths)
    fast = np.abs(samples[:, 1]) > 2 * grid.widths[1]
    assert np.all(np.sign(comp[fast, 0]) == np.sign(samples[fast, 1]))
    assert np.mean(comp[fast, 0] * np.sign(samples[fast, 1])) == pytest.approx(level, rel=0.1)
    assert friction_compensation(identify(problem, x, u, xn), grid, x) is None
    with pytest.raises(lqrl.InvalidParameterError, match="coulomb"):
        identify(problem, x, u, xn, coulomb=2)


def test_identify_recovers_a_dead_zone(problem: lqrl.Problem) -> None:
    from lqrl.control.identify import dead_zone_compensation
    from lqrl.learning.basis import RBFGrid

    rng = np.random.default_rng(8)
    x = rng.uniform(-1, 1, size=(400, 2)) * np.array([3.0, 40.0])
    u = rng.uniform(-10, 10, size=(400, 1))
    width = 2.0
    acting = np.sign(u) * np.maximum(np.abs(u) - width, 0.0)
    xn = x @ problem.A.T + acting @ problem.B.T
    model = identify(problem, x, u, xn, dead_zone=True)
    # exact on the second fit, which leaves the inputs inside the first estimate out
    np.testing.assert_allclose(model.dead_zone, [width], rtol=1e-9)
    np.testing.assert_allclose(model.B, problem.B, rtol=1e-9)
    np.testing.assert_allclose(model.predict(x, u), xn, rtol=0, atol=1e-9)
    grid = RBFGrid(problem.state_low, problem.state_high, (9, 9))
    gain = lqrl.discounted_lqr(problem).L
    comp = grid(x) @ dead_zone_compensation(model, grid, x, gain).T
    far = np.abs(x @ gain.T)[:, 0] > 30          # far from the switching line L x = 0
    assert np.all(np.sign(comp[far, 0]) == np.sign((x @ gain.T)[far, 0]))


def test_identify_drops_transitions_saturated_to_the_box(problem: lqrl.Problem) -> None:
    rng = np.random.default_rng(2)
    with LinearPlant(problem.system, problem.state_low, problem.state_high,
                     problem.input_low, problem.input_high) as plant:
        x, u, xn = collect_transitions(problem, plant, lambda s: np.zeros((len(s), 1)), 20.0,
                                       1.5, 1.0, rng)
    model = identify(problem, x, u, xn)
    assert model.n_dropped > 0      # full-input trials reach the velocity bound
    np.testing.assert_allclose(model.A, problem.A, rtol=0, atol=1e-10)
    np.testing.assert_allclose(model.B, problem.B, rtol=0, atol=1e-10)


class _OneAtATime:
    """A plant that only steps (no batch stepping): the mismatched motor's, wrapped."""

    def __init__(self, plant) -> None:
        self.inner, self.dt = plant, plant.dt

    def reset(self, x0):
        return self.inner.reset(x0)

    def step(self, u):
        return self.inner.step(u)


def test_collect_transitions_batched_equals_one_trial_after_the_other() -> None:
    prob = mismatched_motor()
    lqr = _saturated_lqr(prob, lqrl.discounted_lqr(prob).L)
    with prob.plant() as plant:
        batched = collect_transitions(prob, plant, lqr, 2.2, 0.5, 0.5,
                                      np.random.default_rng(6))
        single = collect_transitions(prob, _OneAtATime(plant), lqr, 2.2, 0.5, 0.5,
                                     np.random.default_rng(6))
    assert batched[0].shape == (440, 2)
    for a, b in zip(batched, single):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    # trials: each starts where the previous left off only within a trial
    x, _, xn = batched
    np.testing.assert_array_equal(x[1:100], xn[:99])


def test_identify_refuses_data_that_do_not_excite_the_input(problem: lqrl.Problem) -> None:
    x = np.random.default_rng(3).uniform(-1, 1, size=(50, 2))
    with pytest.raises(lqrl.InvalidParameterError, match="excite"):
        identify(problem, x, np.zeros(50), x @ problem.A.T)


def test_redesign_on_a_mismatched_linear_plant_is_the_true_models_lqr(
        problem: lqrl.Problem) -> None:
    true = dc_motor_system(DCMotorParameters(J=3 * 3.24e-5))
    rng = np.random.default_rng(4)
    with LinearPlant(true, problem.state_low, problem.state_high, problem.input_low,
                     problem.input_high) as plant:
        seed = lqrl.discounted_lqr(problem)
        x, u, xn = collect_transitions(problem, plant, _saturated_lqr(problem, seed.L), 10.0,
                                       1.5, 0.5, rng)
    design = redesign_lqr(problem, identify(problem, x, u, xn))
    expected = lqrl.discounted_lqr(dc_motor_problem(DCMotorParameters(J=3 * 3.24e-5)))
    np.testing.assert_allclose(design.L, expected.L, rtol=1e-7)
    assert not np.allclose(design.L, seed.L, rtol=1e-2)


def test_guard_refuses_a_worse_candidate_and_accepts_a_better_one(problem: lqrl.Problem) -> None:
    seed = lqrl.discounted_lqr(problem)
    good = _saturated_lqr(problem, seed.L)
    with problem.plant() as plant:
        worse = guard(problem, plant, good, _saturated_lqr(problem, 0.5 * seed.L))
        same = guard(problem, plant, good, _saturated_lqr(problem, seed.L))
        better = guard(problem, plant, _saturated_lqr(problem, 0.5 * seed.L), good,
                       incumbent_returns=worse.candidate_returns)
    assert not worse.accepted and worse.mean_difference < 0
    assert not same.accepted                  # equal to rounding: not published
    assert better.accepted and better.lower_bound > 0
    steps = lqrl.horizon(problem)
    assert worse.plant_seconds == pytest.approx(2 * len(problem.eval_states) * steps * problem.dt)
    assert better.plant_seconds == pytest.approx(worse.plant_seconds / 2)   # incumbent reused


class _NoisyModel:
    """The DC motor's model with Gaussian process noise on the velocity (batch-steps)."""

    def __init__(self, problem: lqrl.Problem, sigma: float, seed: int) -> None:
        self.problem, self.sigma = problem, sigma
        self.rng = np.random.default_rng(seed)
        self.dt = problem.dt

    def batch_step(self, x: np.ndarray, u: np.ndarray, t: float = 0.0) -> np.ndarray:
        p = self.problem
        noise = self.sigma * self.rng.standard_normal(x.shape) * np.array([0.0, 1.0])
        return p.saturate_state(x @ p.A.T + u @ p.B.T + noise)


def test_guard_publishes_an_equal_candidate_rarely_on_a_noisy_plant(
        problem: lqrl.Problem) -> None:
    # identical policies: the true difference is 0, so an acceptance is a false
    # positive, which the one-sided 95 % bound makes a 5 % event per test
    lqr = _saturated_lqr(problem, lqrl.discounted_lqr(problem).L)
    accepted = [guard(problem, _NoisyModel(problem, 2.0, k), lqr, lqr).accepted
                for k in range(20)]
    assert sum(accepted) <= 4          # P(Binomial(20, 0.05) >= 5) < 0.3 %


@pytest.fixture(scope="module")
def motor_run() -> tuple[lqrl.Problem, object]:
    prob = mismatched_motor()
    return prob, LQRRedesign(prob, lqrl.LSPIConfig()).learn(5.0, seed=7)


def test_redesign_run_on_the_mismatched_motor_ends_at_least_at_its_seed(motor_run) -> None:
    prob, res = motor_run
    seed_score = lqrl.score(prob, _saturated_lqr(prob, lqrl.discounted_lqr(prob).L))
    final = lqrl.score(prob, res.policy())
    # by construction: the guard's test states and horizon are the score's
    assert final >= seed_score
    assert res.published == "redesign"
    dec = res.decisions["redesign"]
    assert final == pytest.approx(dec.candidate_mean, rel=1e-12)
    assert seed_score == pytest.approx(dec.incumbent_mean, rel=1e-12)
    # the identified inertia is the plant's (5 J): the velocity pole and input gain
    true = dc_motor_system(DCMotorParameters(J=5 * 3.24e-5))
    np.testing.assert_allclose(res.model.B[1], np.asarray(true.B)[1], rtol=0.05)
    assert res.guard_plant_seconds > 0 and res.identification_seconds == pytest.approx(5.0)
    assert res.summary()["published"] == "redesign"


def test_redesign_run_is_reproducible(motor_run) -> None:
    prob, res = motor_run
    again = LQRRedesign(prob, lqrl.LSPIConfig()).learn(5.0, seed=7)
    np.testing.assert_array_equal(again.gain, res.gain)


def test_redesign_with_correction_never_ends_below_its_incumbent() -> None:
    prob = mismatched_motor()
    cfg = lqrl.LSPIConfig(n_samples=100, sizes=(5, 5), snapshot_interval=1.0)
    res = LQRRedesign(prob, cfg, RedesignConfig(correction=True, identification_time=3.0)
                      ).learn(6.0, seed=0)
    assert set(res.decisions) == {"redesign", "correction"}
    incumbent = res.decisions["correction"].incumbent_mean
    final = lqrl.score(prob, res.policy())
    assert final >= incumbent - 1e-9 * abs(incumbent)
    assert res.times[0] == pytest.approx(3.0) and res.times[-1] == pytest.approx(6.0)
    assert res.n_improvements > 0


def test_train_runs_the_redesign_and_records_the_guard(tmp_path) -> None:
    from lqrl.training import write_run

    prob = mismatched_motor()
    with prob.plant() as plant:
        res = run_experiment(TrainConfig(algorithm="redesign", duration=3.0, score_on="plant"),
                             prob, plant)
    assert res.scores_plant[-1] == pytest.approx(
        res.learning.decisions["redesign"].candidate_mean
        if res.learning.published == "redesign"
        else res.learning.decisions["redesign"].incumbent_mean, rel=1e-12)
    import json

    info = json.loads((write_run(res, tmp_path) / "run.json").read_text())
    assert info["redesign"]["guard_plant_seconds"] > 0


def test_redesign_refuses_checkpoints_by_name() -> None:
    learner = LQRRedesign(dc_motor_problem(), lqrl.LSPIConfig())
    with pytest.raises(lqrl.InvalidParameterError, match="asynchronous"):
        learner.learn(3.0, asynchronous=True)
    with pytest.raises(lqrl.InvalidParameterError, match="exploration"):
        RedesignConfig(exploration=1.5)
    with pytest.raises(lqrl.InvalidParameterError, match=r"redesign\.coulomb"):
        LQRRedesign(dc_motor_problem(), lqrl.LSPIConfig(), RedesignConfig(coulomb=2))


def test_friction_compensation_is_published_only_past_the_guard() -> None:
    prob = mismatched_motor()
    res = LQRRedesign(prob, lqrl.LSPIConfig(), RedesignConfig(coulomb=1)).learn(5.0, seed=3)
    assert set(res.decisions) == {"redesign", "compensation"}
    # the identified friction is of the plant's order (5 mN m = 0.89 V) and of its sign
    assert 0.2 < res.model.coulomb[0] < 1.2
    final = lqrl.score(prob, res.policy())
    seed = res.decisions["redesign"].incumbent_mean
    assert final >= seed
    best = max(d.candidate_mean if d.accepted else d.incumbent_mean
               for d in res.decisions.values())
    assert final == pytest.approx(best, rel=1e-12)
